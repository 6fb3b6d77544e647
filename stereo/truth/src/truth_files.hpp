// What the truth stage's file-level calls (write_ground_truth, write_masks,
// write_truth_and_masks) share: scratch chips of the rectified frame in the
// output folder, the checks of the pair's maps, the GeoTIFF export of a
// frame raster, the bridged LiDAR, the ground truth's passes.
#pragma once

#include <algorithm>
#include <filesystem>
#include <limits>
#include <memory>
#include <string>

#include "tessera/core/chip_file.hpp"
#include "tessera/core/error.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "tessera/stereo/dsm_files.hpp"
#include "tessera/stereo/ground_truth.hpp"
#include "tessera/stereo/rectified_pair.hpp"

namespace tessera::stereo::truth_files {

namespace fs = std::filesystem;

// A scratch chip of width x height in out_dir (removed when it closes).
inline std::unique_ptr<ChipFile> scratch(const fs::path& out_dir, const std::string& tag, i64 width, i64 height,
                                          PixelType type) {
  return dsm_files::scratch_chip(out_dir / "truth", tag, width, height, type);
}

// The chip file of a raster of the rectified frame, scratch in out_dir.
inline std::unique_ptr<ChipFile> frame_chip(const fs::path& out_dir, const std::string& tag, const RectifiedPair& pair,
                                     PixelType type) {
  return dsm_files::scratch_chip(out_dir / "truth", tag, pair.width, pair.height, type);
}

inline void check_map(const RasterSource& map, i64 width, i64 height, const fs::path& path, const char* what) {
  const RasterInfo i = map.info();
  if (i.bands < 2 || i.width != width || i.height != height)
    fail_input("ground truth: ", what, " '", path.string(), "' must have 2 bands of ", width, " x ", height,
               " pixels, it has ", i.bands, " of ", i.width, " x ", i.height);
}

inline void export_frame(const ChipFile& chip, const fs::path& path, const std::string& convention, bool float_nodata,
                  int threads) {
  raster::GeoTiffOptions tiff;
  tiff.threads = std::max(1, threads);
  // zstd's fastest level: a pair's six frame rasters took 21 s at GDAL's
  // default level (9) against 24 s for all its rays; level 1 costs ~10% in size.
  tiff.compression_level = 1;
  tiff.predictor = float_nodata;
  if (float_nodata) tiff.nodata = std::numeric_limits<double>::quiet_NaN();
  tiff.metadata.emplace_back("convention", convention);
  raster::export_geotiff(chip, path, tiff);
}

// The pair's four maps, opened and checked against the frame and image sizes.
struct PairMaps {
  std::unique_ptr<raster::GdalSource> ref_map, sec_map, ref_inv, sec_inv;
};
inline PairMaps open_maps(const RectifiedPair& pair) {
  PairMaps m{raster::GdalSource::open(pair.ref_map()), raster::GdalSource::open(pair.sec_map()),
             raster::GdalSource::open(pair.ref_invmap()), raster::GdalSource::open(pair.sec_invmap())};
  check_map(*m.ref_map, pair.width, pair.height, pair.ref_map(), "the reference map");
  check_map(*m.sec_map, pair.width, pair.height, pair.sec_map(), "the secondary map");
  check_map(*m.ref_inv, pair.reference.width, pair.reference.height, pair.ref_invmap(), "the reference inverse map");
  check_map(*m.sec_inv, pair.secondary.width, pair.secondary.height, pair.sec_invmap(), "the secondary inverse map");
  return m;
}

// The LiDAR as the rays meet it: its grid, its gaps bridged into a scratch
// chip in out_dir (named after `stem`), and the heights every ray spans (the
// valid range widened by margin_m). `what` names the stage in the error for a
// LiDAR without data.
struct BridgedLidar {
  geometry::DsmGrid grid;
  std::unique_ptr<ChipFile> filled;
  LidarGapSummary gaps;
  double h_bottom = 0, h_top = 0;
};
inline BridgedLidar bridge_lidar(const fs::path& lidar, const fs::path& out_dir, const char* stem,
                                 const geometry::GapFillOptions& gaps, double margin_m, const StreamOptions& stream,
                                 const char* what) {
  BridgedLidar b;
  b.grid = geometry::read_dsm_grid(lidar);
  const auto source = raster::GdalSource::open(lidar);
  b.filled = dsm_files::scratch_chip(out_dir / stem, "lidar", b.grid, PixelType::F32);
  b.gaps = bridge_lidar_gaps(*source, *b.filled, gaps, stream);
  if (b.gaps.valid == 0) fail_input(what, ": the LiDAR '", lidar.string(), "' has no valid cell");
  b.h_top = b.gaps.h_max + margin_m;
  b.h_bottom = b.gaps.h_min - margin_m;
  return b;
}

// The rectified views' building masks, made by the ground truth's own rays
// (write_truth_and_masks): the buildings on the LiDAR's grid (nonzero =
// building) and a U8 scratch chip of the frame per view.
struct RectViewMasks {
  const RasterSource* buildings = nullptr;
  ChipFile* ref = nullptr;
  ChipFile* sec = nullptr;
};

// write_ground_truth's work once the LiDAR is bridged: both directions'
// rays, the exact check, the LRRL check and the frame rasters in out_dir;
// with `masks`, the same rays fill the rectified views' masks (and count
// building_pixels). Leaves seconds and gaps_seconds to the caller, and
// truth.json. (ground_truth.cpp)
GroundTruthSummary ground_truth_on(const RectifiedPair& pair, const PairMaps& maps, const BridgedLidar& bridged,
                                   const fs::path& out_dir, const GroundTruthOptions& options,
                                   const RectViewMasks* masks);

}  // namespace tessera::stereo::truth_files
