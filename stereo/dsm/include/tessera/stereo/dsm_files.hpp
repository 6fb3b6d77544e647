// What the DSM stages' file-level calls (write_pairwise_dsm, write_fused_dsm,
// write_aligned_lidar) share: scratch chips beside the output, the GeoTIFF
// export of a raster on a DSM grid, and the JSON summary beside it.
//
// Scratch chips are named "<out>.<tag>-<pid>.chip" in out's folder (created
// if missing) and never committed: they vanish when their ChipFile closes,
// whatever happens. Exports and summaries are published atomically.
#pragma once

#include <nlohmann/json.hpp>

#include <filesystem>
#include <memory>
#include <optional>
#include <string>

#include "tessera/core/chip_file.hpp"
#include "tessera/geometry/dsm_grid.hpp"

namespace tessera::stereo::dsm_files {

// A scratch chip of the grid's size (or width x height) beside `out`.
std::unique_ptr<ChipFile> scratch_chip(const std::filesystem::path& out, const std::string& tag,
                                       const geometry::DsmGrid& grid, PixelType type);
std::unique_ptr<ChipFile> scratch_chip(const std::filesystem::path& out, const std::string& tag, i64 width, i64 height,
                                       PixelType type);

// Exports `chip` as a tiled GeoTIFF at `path` with the grid's georeferencing,
// the given extra metadata items and nodata (NaN for heights; none for
// counts), compressed on `threads` threads; a Cloud Optimized GeoTIFF
// (with overviews) when `cog`.
void export_on_grid(const ChipFile& chip, const geometry::DsmGrid& grid, const std::filesystem::path& path,
                    const Metadata& extra, std::optional<double> nodata, int threads, bool cog = false);

// The summary at out with the extension .json.
void write_summary(const std::filesystem::path& out, const nlohmann::json& summary);

}  // namespace tessera::stereo::dsm_files
