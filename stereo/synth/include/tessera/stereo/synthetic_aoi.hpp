// write_synthetic_aoi(): a complete synthetic AOI with exact truth, laid out
// like the real inputs of the pipeline:
//
//   DIR/images/<id>.tif    11-bit UInt16 GeoTIFF per image, rendered from the
//                          scene by its physical pushbroom camera, with the
//                          RPC fitted to that camera in the RPC tags, offset by
//                          a known injected bias (dx, dy) of a few pixels:
//                          written RPC(X) = true projection(X) + bias
//                          (none when inject_bias is false: truth.json's
//                          "biases_injected" says which, and the biases it
//                          lists are then zero).
//   DIR/images/<id>.IMD    DigitalGlobe-style metadata: acquisition time, sun
//                          and satellite azimuth/elevation, off-nadir angle,
//                          absCalFactor and effectiveBandwidth (WorldView-3
//                          panchromatic values, absCalFactor set so that the
//                          ToA reflectance (toa.hpp) of a flat sunlit surface
//                          is its albedo under this renderer's radiometry,
//                          but for the calibration's offset, the Earth-Sun
//                          distance and the sky term).
//   DIR/aoi.kml            the AOI square (lon/lat polygon).
//   DIR/lidar.tif          a LiDAR DSM on the scene's UTM grid (gsd), Gaussian
//                          noise (lidar_noise_m), NaN gaps over water, and a
//                          known shift: lidar(E, N) = dsm(E - dx, N - dy) + dz.
//   DIR/truth/dsm.tif      the true DSM (F32, m above WGS84) on the UTM grid;
//   DIR/truth/labels.tif   the labels (LAS codes: 2 ground, 5 tree,
//                          6 building, 9 water, 11 road);
//   DIR/truth/points_<id>.tif  per image, the exact surface point each pixel
//                          centre's ray hit when it was rendered (float64,
//                          3 bands: easting, northing on the UTM grid, height
//                          above WGS84; NaN where none); write_points = false
//                          skips them (24 bytes a pixel before compression).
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

#include <Eigen/Core>

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "tessera/core/raster_source.hpp"
#include "tessera/core/stream.hpp"
#include "tessera/geometry/synth/pushbroom_camera.hpp"
#include "tessera/geometry/synth/random.hpp"
#include "tessera/geometry/synth/render.hpp"
#include "tessera/geometry/synth/scene.hpp"

namespace tessera::stereo {

struct SyntheticAoiOptions {
  std::filesystem::path out_dir;   // created if missing
  i64 size = 5000;                 // AOI side in pixels (= image side), 64 .. 50000
  int images = 6;                  // 2 .. 60
  std::uint64_t seed = 1;
  double gsd_m = 0.3;              // ground sample at nadir and DSM cell size, 0.1 .. 5 m (size x gsd_m >= 16 m)
  double centre_lon_deg = -81.66;  // AOI centre
  double centre_lat_deg = 30.32;   // |lat| < 70
  double lidar_noise_m = 0.05;     // 0 .. 5
  bool inject_bias = true;         // false: the written RPCs are the true ones (the rest of the AOI is unchanged)
  bool write_points = true;        // truth/points_<id>.tif (false: not written; the rest is unchanged)
  StreamOptions stream;            // tiles, threads, memory budget
  // Throws InputError naming the option and what is allowed ("synthetic AOI
  // option size = 20: must lie in [64, 50000] pixels"), the stream's too.
  void validate() const;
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

// The steps of write_synthetic_aoi() that hold logic of their own, exposed
// for their tests (tests/stereo/synthetic_aoi_test.cpp). The random draws of
// an AOI come from one sequential Rng, taken in a fixed order (per image:
// acquisition, camera, then injected bias; after the images: the LiDAR
// shift), so each step that draws takes the generator and draws a fixed
// number of values.
namespace synthetic_aoi_steps {

namespace gs = geometry::synth;

// The civil date (UTC midnight) of a day number (days since 1970-01-01).
gs::DateTime date_of_day(std::int64_t day);

// One image's acquisition: its date and time, and the same as fractional
// days since 1970-01-01.
struct Acquisition {
  gs::DateTime when;
  double day = 0;
};

// The acquisition of image k (0-based) of an AOI centred at longitude
// centre_lon_deg: images come in pairs, image 2m + 1 6 to 20 days after
// image 2m, pairs ~115 days apart from base_day, each date jittered by 0 to 4
// days; so pairs fewer than 25 days apart and pairs 100 to 250 days apart
// both exist. The time is 10:45 local solar time +- 0.3 h (sun-synchronous
// morning pass). Draws three values.
Acquisition acquisition(gs::Rng& rng, std::int64_t base_day, int k, double centre_lon_deg);

// Where the AOI lies: its square's corners and the heights of its surface.
struct AoiFrame {
  std::vector<Eigen::Vector2d> corners_lonlat;  // NW, NE, SE, SW corners (lon, lat degrees)
  double h_min = 0, h_max = 0;                  // the scene's heights with 5 m margins (RPC fits, pipeline config)
  int utm_epsg = 0;                             // of the scene's grid
};

// The AOI square of side aoi_m metres centred on the scene's grid, in lon/lat.
AoiFrame aoi_frame(const gs::Scene& scene, double aoi_m);

// The DigitalGlobe-style .IMD of image `id` seen by `camera` at `when`:
// product fields, the image's corners (UL, UR, LR, LL at the target height,
// lon/lat), WorldView-3 panchromatic calibration (absCalFactor chosen so that
// the ToA reflectance of the renderer's DN equals the albedo: see the
// header's top), line timing, the sun and the satellite's view angles.
std::string imd_text(const std::string& id, const gs::DateTime& when, const gs::SunPosition& sun,
                     const gs::PushbroomCamera::ViewAngles& view, const gs::PushbroomCamera& camera,
                     const std::vector<Eigen::Vector2d>& corners_lonlat);

// aoi.kml: the AOI square as a closed lon/lat polygon (height 0).
std::string kml_text(std::uint64_t seed, const AoiFrame& frame);

// aoi.json: the pipeline's configuration of the AOI, paths relative to the
// AOI's folder (images/<id>.tif and images/<id>.IMD for each id, aoi.kml,
// lidar.tif, truth/truth.json), with the AOI's corners, height range, UTM
// EPSG code and ground sample.
std::string aoi_config_text(const SyntheticAoiOptions& options, const AoiFrame& frame,
                            const std::vector<std::string>& image_ids);

// The known shift of the LiDAR against the true DSM, in metres:
// lidar(E, N) = dsm(E - dx, N - dy) + dz.
struct LidarShift {
  double dx = 0, dy = 0, dz = 0;
};

// About a metre horizontally (0.8 to 1.2 m) in a random direction, half a
// metre to a metre vertically, up or down. Draws four values.
LidarShift draw_lidar_shift(gs::Rng& rng);

// The LiDAR DSM on the scene's grid, computed per window read: the scene's
// surface shifted by `shift`, plus Gaussian noise of sigma metres (a
// counter-based draw of (seed, cell), so any window gives the same values),
// NaN where the shifted surface is water (a LiDAR sees no return there).
class SyntheticLidar final : public RasterSource {
 public:
  // `scene` must outlive the raster.
  SyntheticLidar(const gs::Scene& scene, const LidarShift& shift, double sigma_m, std::uint64_t seed)
      : scene_(scene), shift_(shift), sigma_(sigma_m), seed_(seed) {}
  RasterInfo info() const override;
  void read(int band, const Rect& window, const AnyView& dst) const override;
  std::string describe() const override { return "synthetic LiDAR"; }

 private:
  const gs::Scene& scene_;
  LidarShift shift_;
  double sigma_;
  std::uint64_t seed_;
};

}  // namespace synthetic_aoi_steps

}  // namespace tessera::stereo
