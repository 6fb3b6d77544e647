// write_synthetic_aoi(): a complete synthetic AOI with exact truth, laid out
// like the real inputs of the pipeline:
//
//   DIR/images/<id>.tif    11-bit UInt16 GeoTIFF per image, rendered from the
//                          scene by its physical pushbroom camera, with the
//                          RPC fitted to that camera in the RPC tags, offset by
//                          a known injected bias (dx, dy) of a few pixels:
//                          written RPC(X) = true projection(X) + bias.
//   DIR/images/<id>.IMD    DigitalGlobe-style metadata: acquisition time, sun
//                          and satellite azimuth/elevation, off-nadir angle,
//                          absCalFactor and effectiveBandwidth (WorldView-3
//                          panchromatic values, absCalFactor set so that the
//                          ToA reflectance of a flat sunlit surface equals its
//                          albedo under this renderer's radiometry).
//   DIR/aoi.kml            the AOI square (lon/lat polygon).
//   DIR/lidar.tif          a LiDAR DSM on the scene's UTM grid (gsd), Gaussian
//                          noise (lidar_noise_m), NaN gaps over water, and a
//                          known shift: lidar(E, N) = dsm(E - dx, N - dy) + dz.
//   DIR/truth/dsm.tif      the true DSM (F32, m above WGS84) on the UTM grid;
//   DIR/truth/labels.tif   the labels (LAS codes: 2 ground, 5 tree,
//                          6 building, 9 water, 11 road);
//   DIR/truth/truth.json   injected biases, camera parameters (orbit, attitude,
//                          jitter), the acquisition schedule and its pairs,
//                          RPC fit residuals on held-out points, the LiDAR
//                          shift, the true (unbiased) RPCs, the scene summary.
//   DIR/aoi.json           a ready configuration for the pipeline.
//
// The scene's grid is 1.3 times the AOI on a side so that every image, whose
// footprint exceeds the AOI off nadir, sees real scene everywhere. Dates are
// spread over the seasons in pairs: pairs fewer than 25 days apart and pairs
// 100 to 250 days apart both exist. Everything is a function of the seed.
// Rasters are streamed through the engine (DSM computed per tile window),
// so memory follows the budget, not the AOI size. Every file is published
// atomically (temporary name, then rename).
//
// Failure modes: invalid options are InputError naming the option; I/O
// failures are InputError naming the file.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "tessera/core/stream.hpp"

namespace tessera::stereo {

struct SyntheticAoiOptions {
  std::filesystem::path out_dir;   // created if missing
  i64 size = 5000;                 // AOI side in pixels (= image side), 64 .. 50000
  int images = 6;                  // 2 .. 40
  std::uint64_t seed = 1;
  double gsd_m = 0.3;              // ground sample at nadir and DSM cell size
  double centre_lon_deg = -81.66;  // AOI centre
  double centre_lat_deg = 30.32;
  double lidar_noise_m = 0.05;
  StreamOptions stream;            // tiles, threads, memory budget
  std::string validate() const;    // empty when valid
};

struct SyntheticAoiSummary {
  int images = 0;
  i64 size = 0;
  double worst_fit_rms_px = 0, worst_fit_max_px = 0;  // RPC fits, held-out points
  double render_seconds = 0, seconds = 0;
  std::vector<std::filesystem::path> files;
  std::string brief() const;
};

SyntheticAoiSummary write_synthetic_aoi(const SyntheticAoiOptions& options);

}  // namespace tessera::stereo
