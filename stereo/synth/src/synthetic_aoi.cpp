#include "tessera/stereo/synthetic_aoi.hpp"
#include "tessera/stereo/rectified_pair.hpp"

#include "tessera/core/atomic_file.hpp"
#include "tessera/stereo/toa.hpp"

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <numbers>
#include <sstream>

#include "tessera/core/chip_file.hpp"
#include "tessera/core/error.hpp"
#include "tessera/core/timer.hpp"
#include "tessera/geometry/rpc.hpp"
#include "tessera/geometry/rpc_fit.hpp"
#include "tessera/geometry/synth/random.hpp"
#include "tessera/geometry/synth/render.hpp"
#include "tessera/raster/crs.hpp"
#include "tessera/raster/gdal_io.hpp"

namespace tessera::stereo {
namespace {

namespace fs = std::filesystem;
namespace gs = tessera::geometry::synth;
using json = nlohmann::json;
using namespace synthetic_aoi_steps;

// WorldView-3 panchromatic band (DigitalGlobe radiometric use notes).
constexpr double kEffectiveBandwidth = 0.2896;  // um

// Writes text to path atomically.
void write_text(const fs::path& path, const std::string& text) { write_file_atomically(path, text); }

// The output folder and its sub-folders, created if missing; .work holds the
// images' chips while they render (removed at the end).
struct AoiFolder {
  fs::path root, images, truth, work;
};

AoiFolder make_folders(const fs::path& dir) {
  const AoiFolder folder{dir, dir / "images", dir / "truth", dir / ".work"};
  std::error_code ec;
  for (const fs::path& d : {folder.root, folder.images, folder.truth, folder.work}) {
    fs::create_directories(d, ec);
    if (ec) fail_input("synthetic AOI: cannot create '", d.string(), "': ", ec.message());
  }
  return folder;
}

// The AOI's side on the ground (m).
double aoi_side_m(const SyntheticAoiOptions& options) { return static_cast<double>(options.size) * options.gsd_m; }

// The scene: 1.3 times the AOI on a side so that every image, whose footprint
// exceeds the AOI off nadir, sees real scene everywhere.
gs::SceneOptions scene_options(const SyntheticAoiOptions& options) {
  gs::SceneOptions so;
  so.seed = options.seed;
  so.gsd_m = options.gsd_m;
  so.centre_lon_deg = options.centre_lon_deg;
  so.centre_lat_deg = options.centre_lat_deg;
  so.size_m = 1.3 * aoi_side_m(options);
  return so;
}

// The first day of the schedule: early January 2015, a few days' jitter.
std::int64_t schedule_base_day(gs::Rng& rng) {
  return static_cast<std::int64_t>(gs::DateTime{2015, 1, 5, 0}.days_since_epoch()) + rng.integer(0, 20);
}

// Image k's id (0-based k): synth_01, synth_02, ... (its files' base name).
std::string image_id(int k) {
  char id[32];
  std::snprintf(id, sizeof id, "synth_%02d", k + 1);
  return id;
}

// Image k's physical camera: looking at the AOI centre from a random
// direction 5 to 30 degrees off nadir, on a descending track (heading
// 192 +- 3 degrees), with its own jitter; one image pixel per AOI pixel.
// Draws three values.
gs::PushbroomOptions camera_options(gs::Rng& rng, const SyntheticAoiOptions& options, int k, const gs::Geodetic& target) {
  gs::PushbroomOptions po;
  po.target = target;
  po.off_nadir_deg = rng.uniform(5.0, 30.0);
  po.satellite_azimuth_deg = rng.uniform(0.0, 360.0);
  po.heading_deg = 192.0 + rng.uniform(-3.0, 3.0);
  po.gsd_m = options.gsd_m;
  po.width = po.height = options.size;
  po.jitter = gs::default_jitter(gs::hash_coords(options.seed, 0x717, k));
  return po;
}

// An image rendered into a chip under a temporary name (blocks of the
// stream's tile size, so tiles write whole blocks), with its surface points
// in a second chip when asked. The chips are never committed: their files
// are removed with the RenderedChip.
struct RenderedChip {
  std::unique_ptr<ChipFile> chip, points;
  gs::RenderSummary summary;
  double seconds = 0;
};

RenderedChip render_chip(const gs::Scene& scene, const gs::PushbroomCamera& camera, const gs::RenderOptions& ro,
                         const fs::path& chip_path, bool with_points, const StreamOptions& stream_options) {
  ChipInfo chip_info;
  chip_info.width = camera.width();
  chip_info.height = camera.height();
  chip_info.type = PixelType::U16;
  chip_info.block_width = stream_options.tile_width;
  chip_info.block_height = stream_options.tile_height;
  RenderedChip r;
  r.chip = ChipFile::create(chip_path, chip_info);
  if (with_points) {
    ChipInfo points_info = chip_info;
    points_info.type = PixelType::F64;
    points_info.bands = 3;
    points_info.nodata = std::numeric_limits<double>::quiet_NaN();
    fs::path points_path = chip_path;
    points_path.replace_extension(".points.chip");
    r.points = ChipFile::create(points_path, points_info);
  }
  const gs::SceneRaster dsm(scene, gs::SceneBand::Dsm);
  const Stopwatch render;
  r.summary = gs::render_image(scene, dsm, camera, ro, *r.chip, stream_options, r.points.get());
  r.seconds = render.seconds();
  return r;
}

// truth/points_<id>.tif: the surface point of every pixel (easting, northing,
// height; float64, NaN where none), lossless with the floating-point predictor.
void export_points(const ChipFile& points, const gs::Scene& scene, const fs::path& path, int threads) {
  raster::GeoTiffOptions tiff;
  tiff.threads = threads;
  tiff.metadata.emplace_back("points_bands", "easting northing height");
  tiff.metadata.emplace_back("points_crs", "EPSG:" + std::to_string(scene.projection().zone().epsg()));
  tiff.metadata.emplace_back("points_convention",
                             "the surface point the renderer's ray of each pixel centre hit; height in m above "
                             "WGS84; NaN where the ray met no surface");
  raster::export_geotiff(points, path, tiff);
}

// The bias injected into an image's written RPC, in pixels: each of dx, dy
// uniform in [-4, 4] (what bias correction must find). Draws two values.
struct InjectedBias {
  double dx = 0, dy = 0;
};

InjectedBias draw_bias(gs::Rng& rng) {
  InjectedBias b;
  b.dx = rng.uniform(-4.0, 4.0);
  b.dy = rng.uniform(-4.0, 4.0);
  return b;
}

// The image as an 11-bit UInt16 GeoTIFF carrying `rpc` in its RPC tags.
void export_image(const ChipFile& chip, const geometry::RpcModel& rpc, const fs::path& path, int threads) {
  raster::GeoTiffOptions tiff;
  tiff.threads = threads;
  for (const auto& [key, value] : geometry::rpc_to_metadata(rpc)) tiff.metadata.emplace_back(raster::kRpcPrefix + key, value);
  raster::export_geotiff(chip, path, tiff);
}

// The image's corners (UL, UR, LR, LL) at height h, lon/lat.
std::vector<Eigen::Vector2d> image_corners(const gs::PushbroomCamera& camera, double h) {
  const double right = static_cast<double>(camera.width() - 1), bottom = static_cast<double>(camera.height() - 1);
  std::vector<Eigen::Vector2d> corners;
  for (const auto& [x, y] : {std::pair{0.0, 0.0}, std::pair{right, 0.0}, std::pair{right, bottom}, std::pair{0.0, bottom}}) {
    const gs::Geodetic g = camera.localize(x, y, h);
    corners.emplace_back(g.lon_deg, g.lat_deg);
  }
  return corners;
}

// The camera's jitter terms as truth.json records them.
json jitter_json(const std::vector<gs::JitterTerm>& terms) {
  json jitter = json::array();
  for (const gs::JitterTerm& t : terms)
    jitter.push_back({{"axis", t.axis == gs::JitterAxis::Roll ? "roll" : t.axis == gs::JitterAxis::Pitch ? "pitch" : "yaw"},
                      {"amplitude_urad", t.amplitude_urad},
                      {"frequency_hz", t.frequency_hz},
                      {"phase_rad", t.phase_rad}});
  return jitter;
}

// What one image leaves for the AOI's truth and configuration.
struct WrittenImage {
  std::string id;
  double day = 0;  // fractional days since 1970-01-01
  json truth;      // its entry of truth.json's "images"
};

// Everything an image's truth entry records: its acquisition and sun, the
// injected bias, the fit's residuals, the true (unbiased) RPC and the camera.
json image_truth_json(const std::string& id, const Acquisition& acq, const gs::RenderSummary& rendered,
                      const InjectedBias& bias, const geometry::RpcFit& fit, const gs::PushbroomCamera& camera,
                      const gs::PushbroomCamera::ViewAngles& view) {
  const gs::PushbroomOptions& po = camera.options();
  return {
      {"id", id},
      {"acquisition_time", acq.when.iso8601()},
      {"day", acq.day},
      {"sun_azimuth_deg", rendered.sun.azimuth_deg},
      {"sun_elevation_deg", rendered.sun.elevation_deg},
      {"leaf_on", rendered.leaf_on},
      {"shadowed_share", static_cast<double>(rendered.shadowed) / static_cast<double>(rendered.pixels)},
      {"injected_bias_px", {{"dx", bias.dx}, {"dy", bias.dy}}},
      {"rpc_fit", {{"fit_points", fit.summary.fit_points}, {"check_points", fit.summary.check_points},
                   {"fit_rms_px", fit.summary.fit_rms_px}, {"fit_max_px", fit.summary.fit_max_px},
                   {"check_rms_px", fit.summary.check_rms_px}, {"check_max_px", fit.summary.check_max_px}}},
      {"true_rpc", rpc_to_json(fit.rpc)},
      {"camera", {{"altitude_m", po.altitude_m}, {"ground_speed_mps", po.ground_speed_mps},
                  {"heading_deg", po.heading_deg}, {"off_nadir_deg", po.off_nadir_deg},
                  {"satellite_azimuth_deg", po.satellite_azimuth_deg}, {"gsd_m", po.gsd_m},
                  {"focal_px", camera.focal_px()}, {"line_period_s", camera.line_period_s()},
                  {"satellite_elevation_deg", view.satellite_elevation_deg}, {"jitter", jitter_json(po.jitter)}}},
  };
}

// What every image of the AOI shares.
struct AoiContext {
  const SyntheticAoiOptions& options;
  const AoiFolder& folder;
  const gs::Scene& scene;
  const AoiFrame& frame;
  std::int64_t base_day;
};

// Image k: its acquisition and camera, the rendering, the fitted RPC with the
// injected bias, the GeoTIFF and the .IMD; adds its files, render time and
// fit residuals to the summary.
WrittenImage write_image(const AoiContext& aoi, int k, gs::Rng& rng, SyntheticAoiSummary& summary) {
  const SyntheticAoiOptions& options = aoi.options;
  const std::string id = image_id(k);
  const Acquisition acq = acquisition(rng, aoi.base_day, k, options.centre_lon_deg);
  const gs::Geodetic target{options.centre_lon_deg, options.centre_lat_deg, aoi.scene.options().base_height_m};
  const gs::PushbroomCamera camera(camera_options(rng, options, k, target));

  gs::RenderOptions ro;
  ro.when = acq.when;
  ro.noise_seed = gs::hash_coords(options.seed, 0x9015e, k);
  const RenderedChip rendered =
      render_chip(aoi.scene, camera, ro, aoi.folder.work / (id + ".chip"), options.write_points, options.stream);
  summary.render_seconds += rendered.seconds;

  const geometry::RpcFit fit = gs::fit_camera_rpc(camera, aoi.frame.h_min, aoi.frame.h_max);
  summary.worst_fit_rms_px = std::max(summary.worst_fit_rms_px, fit.summary.check_rms_px);
  summary.worst_fit_max_px = std::max(summary.worst_fit_max_px, fit.summary.check_max_px);
  // Drawn even when not injected, so that the rest of the AOI is the same.
  const InjectedBias drawn = draw_bias(rng);
  const InjectedBias bias = options.inject_bias ? drawn : InjectedBias{};
  const fs::path image_path = aoi.folder.images / (id + ".tif");
  export_image(*rendered.chip, geometry::apply_bias(fit.rpc, bias.dx, bias.dy), image_path,
               std::max(1, options.stream.threads));
  summary.files.push_back(image_path);
  if (rendered.points) {
    const fs::path points_path = aoi.folder.truth / ("points_" + id + ".tif");
    export_points(*rendered.points, aoi.scene, points_path, std::max(1, options.stream.threads));
    summary.files.push_back(points_path);
  }

  const gs::PushbroomCamera::ViewAngles view = camera.view_angles(target);
  const fs::path imd_path = aoi.folder.images / (id + ".IMD");
  write_text(imd_path, imd_text(id, acq.when, rendered.summary.sun, view, camera, image_corners(camera, target.height)));
  summary.files.push_back(imd_path);
  return {id, acq.day, image_truth_json(id, acq, rendered.summary, bias, fit, camera, view)};
}

// Every pair of images (a before b) and the days between them.
json pairs_json(const std::vector<WrittenImage>& images) {
  json pairs = json::array();
  for (std::size_t a = 0; a < images.size(); ++a)
    for (std::size_t b = a + 1; b < images.size(); ++b)
      pairs.push_back({{"a", images[a].id}, {"b", images[b].id}, {"days_apart", std::abs(images[b].day - images[a].day)}});
  return pairs;
}

// The grid rasters: the LiDAR, the true DSM and the labels, GeoTIFFs on the
// scene's UTM grid, each computed per window as it is written.
void write_grid_rasters(const gs::Scene& scene, const SyntheticLidar& lidar, const AoiFolder& folder, int threads,
                        std::vector<fs::path>& files) {
  raster::GeoTiffOptions grid_tiff;
  grid_tiff.metadata = scene.grid().metadata();  // geotransform and UTM WKT
  grid_tiff.threads = threads;
  const gs::SceneRaster dsm(scene, gs::SceneBand::Dsm), labels(scene, gs::SceneBand::Labels);
  for (const auto& [source, path] : {std::pair<const RasterSource*, fs::path>{&lidar, folder.root / "lidar.tif"},
                                     {&dsm, folder.truth / "dsm.tif"},
                                     {&labels, folder.truth / "labels.tif"}}) {
    raster::export_geotiff(*source, path, grid_tiff);
    files.push_back(path);
  }
}

// truth/truth.json: the scene, the LiDAR's shift and noise, the conventions,
// each image's truth and the pairs.
json truth_json(const SyntheticAoiOptions& options, const gs::Scene& scene, const LidarShift& shift,
                const std::vector<WrittenImage>& images) {
  const auto& ss = scene.summary();
  json truth_images = json::array();
  for (const WrittenImage& image : images) truth_images.push_back(image.truth);
  return {
      {"generator", "tessera synth"},
      {"seed", options.seed},
      {"size_px", options.size},
      {"gsd_m", options.gsd_m},
      {"utm_epsg", scene.projection().zone().epsg()},
      {"scene", {{"cells", ss.width}, {"buildings", ss.buildings}, {"gable_roofs", ss.gable_roofs},
                 {"trees", ss.trees}, {"parking_lots", ss.parking_lots}, {"ground_min_m", ss.ground_min_m},
                 {"surface_max_m", ss.surface_max_m},
                 {"water_level_m", std::isfinite(ss.water_level_m) ? json(ss.water_level_m) : json(nullptr)},
                 {"labels", {{"ground", 2}, {"tree", 5}, {"building", 6}, {"water", 9}, {"road", 11}}}}},
      {"lidar_shift_m", {{"dx", shift.dx}, {"dy", shift.dy}, {"dz", shift.dz}}},
      {"lidar_noise_m", options.lidar_noise_m},
      {"biases_injected", options.inject_bias},
      {"bias_convention", "written RPC(lon, lat, h) = true projection + (dx, dy) pixels"},
      {"lidar_convention", "lidar(E, N) = true DSM(E - dx, N - dy) + dz"},
      {"images", truth_images},
      {"pairs", pairs_json(images)},
  };
}

}  // namespace

namespace synthetic_aoi_steps {

gs::DateTime date_of_day(std::int64_t z) {
  // Howard Hinnant's civil_from_days.
  z += 719468;
  const std::int64_t era = (z >= 0 ? z : z - 146096) / 146097;
  const auto doe = static_cast<unsigned>(z - era * 146097);
  const unsigned yoe = (doe - doe / 1460 + doe / 36524 - doe / 146096) / 365;
  const unsigned doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
  const unsigned mp = (5 * doy + 2) / 153;
  gs::DateTime d;
  d.day = static_cast<int>(doy - (153 * mp + 2) / 5 + 1);
  d.month = static_cast<int>(mp < 10 ? mp + 3 : mp - 9);
  d.year = static_cast<int>(static_cast<std::int64_t>(yoe) + era * 400 + (d.month <= 2));
  d.hour_utc = 0;
  return d;
}

Acquisition acquisition(gs::Rng& rng, std::int64_t base_day, int k, double centre_lon_deg) {
  const std::int64_t second_of_pair = rng.integer(6, 20);
  const std::int64_t jitter = rng.integer(0, 4);
  const std::int64_t day = base_day + (k / 2) * 115 + (k % 2) * second_of_pair + jitter;
  Acquisition a;
  a.when = date_of_day(day);
  a.when.hour_utc = std::fmod(10.75 - centre_lon_deg / 15.0 + rng.uniform(-0.3, 0.3) + 48.0, 24.0);
  a.day = static_cast<double>(day) + a.when.hour_utc / 24.0;
  return a;
}

AoiFrame aoi_frame(const gs::Scene& scene, double aoi_m) {
  AoiFrame frame;
  const double c = 0.5 * static_cast<double>(scene.width() - 1);
  const Eigen::Vector2d centre = scene.cell_to_grid(c, c);
  for (const auto& [sx, sy] : {std::pair{-1, 1}, std::pair{1, 1}, std::pair{1, -1}, std::pair{-1, -1}})
    frame.corners_lonlat.push_back(
        scene.projection().to_geodetic(centre.x() + sx * 0.5 * aoi_m, centre.y() + sy * 0.5 * aoi_m));
  frame.h_min = scene.summary().ground_min_m - 5.0;
  frame.h_max = scene.summary().surface_max_m + 5.0;
  frame.utm_epsg = scene.projection().zone().epsg();
  return frame;
}

std::string imd_text(const std::string& id, const gs::DateTime& when, const gs::SunPosition& sun,
                     const gs::PushbroomCamera::ViewAngles& view, const gs::PushbroomCamera& camera,
                     const std::vector<Eigen::Vector2d>& corners_lonlat) {
  const BandCalibration& pan = band_calibration("WV03", "P");
  const double abs_cal = kEffectiveBandwidth * pan.esun / (std::numbers::pi * 2200.0 * pan.gain);
  std::ostringstream o;
  o.precision(10);
  o << "version = \"28.3\";\n"
    << "generationTime = " << when.iso8601() << ";\n"
    << "productOrderId = \"TESSERA_SYNTH_" << id << "\";\n"
    << "productCatalogId = \"" << id << "\";\n"
    << "imageDescriptor = \"ORStandard2A\";\n"
    << "bandId = \"P\";\n"
    << "panSharpenAlgorithm = \"None\";\n"
    << "numRows = " << camera.height() << ";\n"
    << "numColumns = " << camera.width() << ";\n"
    << "productLevel = \"LV1B\";\n"
    << "radiometricLevel = \"Corrected\";\n"
    << "bitsPerPixel = 16;\n"
    << "compressionType = \"None\";\n"
    << "BEGIN_GROUP = BAND_P\n"
    << "\tULLon = " << corners_lonlat[0].x() << ";\n\tULLat = " << corners_lonlat[0].y() << ";\n"
    << "\tURLon = " << corners_lonlat[1].x() << ";\n\tURLat = " << corners_lonlat[1].y() << ";\n"
    << "\tLRLon = " << corners_lonlat[2].x() << ";\n\tLRLat = " << corners_lonlat[2].y() << ";\n"
    << "\tLLLon = " << corners_lonlat[3].x() << ";\n\tLLLat = " << corners_lonlat[3].y() << ";\n"
    << "\tabsCalFactor = " << abs_cal << ";\n"
    << "\teffectiveBandwidth = " << kEffectiveBandwidth << ";\n"
    << "END_GROUP = BAND_P\n"
    << "BEGIN_GROUP = IMAGE_1\n"
    << "\tsatId = \"WV03\";\n"
    << "\tmode = \"FullSwath\";\n"
    << "\tscanDirection = \"Forward\";\n"
    << "\tfirstLineTime = " << gs::DateTime{when.year, when.month, when.day,
                                             when.hour_utc + camera.line_time(0) / 3600.0}.iso8601() << ";\n"
    << "\tavgLineRate = " << 1.0 / camera.line_period_s() << ";\n"
    << "\texposureDuration = " << camera.line_period_s() << ";\n"
    << "\tminCollectedRowGSD = " << camera.options().gsd_m << ";\n"
    << "\tmeanSunAz = " << sun.azimuth_deg << ";\n"
    << "\tmeanSunEl = " << sun.elevation_deg << ";\n"
    << "\tmeanSatAz = " << view.satellite_azimuth_deg << ";\n"
    << "\tmeanSatEl = " << view.satellite_elevation_deg << ";\n"
    << "\tmeanOffNadirViewAngle = " << view.off_nadir_deg << ";\n"
    << "\tcloudCover = 0.0;\n"
    << "END_GROUP = IMAGE_1\n"
    << "END;\n";
  return o.str();
}

std::string kml_text(std::uint64_t seed, const AoiFrame& frame) {
  const std::vector<Eigen::Vector2d>& corners = frame.corners_lonlat;
  std::ostringstream kml;
  kml.precision(12);
  kml << "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<kml xmlns=\"http://www.opengis.net/kml/2.2\">\n"
      << "<Placemark><name>synthetic AOI seed " << seed << "</name><Polygon><outerBoundaryIs><LinearRing><coordinates>\n";
  for (std::size_t k = 0; k <= corners.size(); ++k)
    kml << corners[k % corners.size()].x() << "," << corners[k % corners.size()].y() << ",0\n";
  kml << "</coordinates></LinearRing></outerBoundaryIs></Polygon></Placemark>\n</kml>\n";
  return kml.str();
}

std::string aoi_config_text(const SyntheticAoiOptions& options, const AoiFrame& frame,
                            const std::vector<std::string>& image_ids) {
  json images = json::array();
  for (const std::string& id : image_ids)
    images.push_back({{"id", id}, {"image", "images/" + id + ".tif"}, {"imd", "images/" + id + ".IMD"}});
  json corners = json::array();
  for (const auto& p : frame.corners_lonlat) corners.push_back({p.x(), p.y()});
  const json config = {
      {"name", "synthetic AOI (seed " + std::to_string(options.seed) + ")"},
      {"images", images},
      {"aoi_kml", "aoi.kml"},
      {"aoi_lonlat", corners},
      {"lidar", "lidar.tif"},
      {"height_range_m", {frame.h_min, frame.h_max}},
      {"utm_epsg", frame.utm_epsg},
      {"gsd_m", options.gsd_m},
      {"truth", "truth/truth.json"},
  };
  return config.dump(2) + "\n";
}

LidarShift draw_lidar_shift(gs::Rng& rng) {
  const double shift = rng.uniform(0.8, 1.2), shift_angle = rng.uniform(0.0, 2.0 * std::numbers::pi);
  const double vertical = rng.uniform(0.5, 1.0);
  const double sign = rng.chance(0.5) ? 1.0 : -1.0;
  return LidarShift{shift * std::cos(shift_angle), shift * std::sin(shift_angle), vertical * sign};
}

RasterInfo SyntheticLidar::info() const { return RasterInfo{scene_.width(), scene_.height(), 1, PixelType::F32, {}}; }

void SyntheticLidar::read(int, const Rect& window, const AnyView& dst) const {
  const View<float> v = dst.as<float>();
  for (i64 y = window.y; y < window.bottom(); ++y)
    for (i64 x = window.x; x < window.right(); ++x) {
      const Eigen::Vector2d en = scene_.cell_to_grid(static_cast<double>(x), static_cast<double>(y));
      const gs::SurfaceSample s = scene_.sample(en.x() - shift_.dx, en.y() - shift_.dy, false);
      if (s.label == gs::Label::Water) {
        v(x, y) = std::numeric_limits<float>::quiet_NaN();
        continue;
      }
      const double u1 = 1.0 - gs::hash_uniform(seed_, x, y, 1), u2 = gs::hash_uniform(seed_, x, y, 2);
      const double z = std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
      v(x, y) = static_cast<float>(s.height + shift_.dz + sigma_ * z);
    }
}

}  // namespace synthetic_aoi_steps

void SyntheticAoiOptions::validate() const {
  const char* what = "synthetic AOI option ";
  if (out_dir.empty()) fail_input(what, "out_dir is empty: must name the output folder");
  if (size < 64 || size > 50000) fail_input(what, "size = ", size, ": must lie in [64, 50000] pixels");
  if (images < 2 || images > 60) fail_input(what, "images = ", images, ": must lie in [2, 60]");
  if (!(gsd_m >= 0.1 && gsd_m <= 5)) fail_input(what, "gsd_m = ", gsd_m, ": must lie in [0.1, 5] m");
  if (static_cast<double>(size) * gsd_m < 16)
    fail_input("synthetic AOI options size x gsd_m = ", size, " x ", gsd_m, " = ", static_cast<double>(size) * gsd_m,
               " m: the AOI must be at least 16 m on a side");
  if (!(centre_lon_deg >= -180 && centre_lon_deg <= 180))
    fail_input(what, "centre_lon_deg = ", centre_lon_deg, ": must lie in [-180, 180] deg");
  if (!(centre_lat_deg > -70 && centre_lat_deg < 70))
    fail_input(what, "centre_lat_deg = ", centre_lat_deg, ": must lie in (-70, 70) deg");
  if (!(lidar_noise_m >= 0 && lidar_noise_m <= 5))
    fail_input(what, "lidar_noise_m = ", lidar_noise_m, ": must lie in [0, 5] m");
  stream.validate();
}

std::string SyntheticAoiSummary::brief() const {
  char buf[256];
  std::snprintf(buf, sizeof buf,
                "synthetic AOI: %d images of %lld x %lld px, RPC fits held-out RMS <= %.2e px (max %.2e), "
                "render %.1f s, total %.1f s, %zu files",
                images, static_cast<long long>(size), static_cast<long long>(size), worst_fit_rms_px,
                worst_fit_max_px, render_seconds, seconds, files.size());
  return buf;
}

// The steps in order: the folder, the scene and the AOI's frame, the images,
// the grid rasters (LiDAR and truth), then the KML, truth.json and aoi.json.
// The order of the steps that draw from `rng` fixes the AOI of a seed.
SyntheticAoiSummary write_synthetic_aoi(const SyntheticAoiOptions& options) {
  const Stopwatch timer;
  options.validate();
  const AoiFolder folder = make_folders(options.out_dir);
  SyntheticAoiSummary summary;
  summary.size = options.size;
  summary.images = options.images;

  const gs::Scene scene(scene_options(options));
  const AoiFrame frame = aoi_frame(scene, aoi_side_m(options));
  gs::Rng rng(gs::hash_coords(options.seed, 0xacc));
  const AoiContext aoi{options, folder, scene, frame, schedule_base_day(rng)};
  std::vector<WrittenImage> images;
  for (int k = 0; k < options.images; ++k) images.push_back(write_image(aoi, k, rng, summary));
  std::error_code ec;
  fs::remove_all(folder.work, ec);

  const LidarShift shift = draw_lidar_shift(rng);
  const SyntheticLidar lidar(scene, shift, options.lidar_noise_m, gs::hash_coords(options.seed, 0x11da));
  write_grid_rasters(scene, lidar, folder, std::max(1, options.stream.threads), summary.files);

  write_text(folder.root / "aoi.kml", kml_text(options.seed, frame));
  summary.files.push_back(folder.root / "aoi.kml");
  write_text(folder.truth / "truth.json", truth_json(options, scene, shift, images).dump(2) + "\n");
  summary.files.push_back(folder.truth / "truth.json");
  std::vector<std::string> ids;
  for (const WrittenImage& image : images) ids.push_back(image.id);
  write_text(folder.root / "aoi.json", aoi_config_text(options, frame, ids));
  summary.files.push_back(folder.root / "aoi.json");
  summary.seconds = timer.seconds();
  return summary;
}

}  // namespace tessera::stereo
