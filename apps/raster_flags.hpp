// Options of the raster commands shared by the executable (remap on chip
// files) and the GDAL command library (convert, quicklook, remap to or from
// GDAL formats): the GeoTIFF output flags and the output-name rule (names
// ending in .tif/.tiff are GeoTIFFs, anything else a chip file). Plain data
// and CLI11 only, so that the executable can parse them without GDAL; the
// GDAL library turns them into raster::GeoTiffOptions (and validates them).
#pragma once

#include <CLI/CLI.hpp>

#include <algorithm>
#include <cctype>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>

namespace tessera::app {

inline bool is_geotiff_name(const std::filesystem::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  return ext == ".tif" || ext == ".tiff";
}

struct TiffFlags {
  std::string compression = "zstd";
  bool cog = false;
  // Unset: raster::GeoTiffOptions' defaults (this header does not depend on GDAL).
  std::optional<bool> predictor;
  std::optional<int> level;
  std::int64_t block = 256;
  std::int64_t chip_block = 500;
};

inline void add_tiff_flags(CLI::App& cmd, TiffFlags& f) {
  cmd.add_option("--compression", f.compression, "GeoTIFF compression: zstd, deflate, lzw, none")
      ->capture_default_str();
  cmd.add_flag("--cog", f.cog, "Write a Cloud Optimized GeoTIFF (with overviews)");
  cmd.add_option("--level", f.level, "Compression level (0: GDAL's default; zstd 1..22, deflate 1..9; default 1)");
  cmd.add_flag("--predictor,!--no-predictor", f.predictor, "The horizontal/floating-point predictor (default: on)");
  cmd.add_option("--block", f.block, "Tile size of a GeoTIFF output (multiple of 16)")->capture_default_str();
  cmd.add_option("--chip-block", f.chip_block, "Block size of a chip output")->capture_default_str();
}

}  // namespace tessera::app
