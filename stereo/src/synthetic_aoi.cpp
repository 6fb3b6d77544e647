#include "tessera/stereo/synthetic_aoi.hpp"

#include "tessera/core/atomic_file.hpp"

#include <nlohmann/json.hpp>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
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

// WorldView-3 panchromatic band (DigitalGlobe radiometric use notes).
constexpr double kEffectiveBandwidth = 0.2896;  // um
constexpr double kEsun = 1574.41;               // W m-2 um-1
constexpr double kGain = 0.923;

// Writes text to path atomically.
void write_text(const fs::path& path, const std::string& text) { write_file_atomically(path, text); }

// Civil date of a day count since 1970-01-01 (Howard Hinnant's algorithm).
void civil_from_days(std::int64_t z, int& y, int& m, int& d) {
  z += 719468;
  const std::int64_t era = (z >= 0 ? z : z - 146096) / 146097;
  const auto doe = static_cast<unsigned>(z - era * 146097);
  const unsigned yoe = (doe - doe / 1460 + doe / 36524 - doe / 146096) / 365;
  const unsigned doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
  const unsigned mp = (5 * doy + 2) / 153;
  d = static_cast<int>(doy - (153 * mp + 2) / 5 + 1);
  m = static_cast<int>(mp < 10 ? mp + 3 : mp - 9);
  y = static_cast<int>(static_cast<std::int64_t>(yoe) + era * 400 + (m <= 2));
}

Metadata grid_metadata(const gs::Scene& scene) {
  const double g = scene.gsd();
  char buf[256];
  std::snprintf(buf, sizeof buf, "%.17g %.17g 0 %.17g 0 %.17g", scene.origin_easting() - 0.5 * g, g,
                scene.origin_northing() + 0.5 * g, -g);
  const geometry::UtmZone& zone = scene.projection().zone();
  return {{raster::kGeoTransformKey, buf}, {raster::kSrsWktKey, raster::utm_zone_wkt(zone.number, zone.north)}};
}

// The LiDAR DSM: the scene's surface shifted by (dx, dy, dz), with noise and
// NaN over water; computed per window.
class LidarRaster final : public RasterSource {
 public:
  LidarRaster(const gs::Scene& scene, double dx, double dy, double dz, double sigma, std::uint64_t seed)
      : scene_(scene), dx_(dx), dy_(dy), dz_(dz), sigma_(sigma), seed_(seed) {}
  RasterInfo info() const override { return RasterInfo{scene_.width(), scene_.height(), 1, PixelType::F32, {}}; }
  void read(int, const Rect& window, const AnyView& dst) const override {
    const View<float> v = dst.as<float>();
    for (i64 y = window.y; y < window.bottom(); ++y)
      for (i64 x = window.x; x < window.right(); ++x) {
        const Eigen::Vector2d en = scene_.cell_to_grid(static_cast<double>(x), static_cast<double>(y));
        const gs::SurfaceSample s = scene_.sample(en.x() - dx_, en.y() - dy_, false);
        if (s.label == gs::Label::Water) {
          v(x, y) = std::numeric_limits<float>::quiet_NaN();
          continue;
        }
        const double u1 = 1.0 - gs::hash_uniform(seed_, x, y, 1), u2 = gs::hash_uniform(seed_, x, y, 2);
        const double z = std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
        v(x, y) = static_cast<float>(s.height + dz_ + sigma_ * z);
      }
  }
  std::string describe() const override { return "synthetic LiDAR"; }

 private:
  const gs::Scene& scene_;
  double dx_, dy_, dz_, sigma_;
  std::uint64_t seed_;
};

std::string imd_text(const std::string& id, const gs::DateTime& when, const gs::SunPosition& sun,
                     const gs::PushbroomCamera::ViewAngles& view, const gs::PushbroomCamera& camera,
                     const std::vector<Eigen::Vector2d>& corners_lonlat) {
  const double abs_cal = kEffectiveBandwidth * kEsun / (std::numbers::pi * 2200.0 * kGain);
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

json rpc_json(const geometry::RpcModel& rpc) {
  json j = json::object();
  for (const auto& [k, v] : geometry::rpc_to_metadata(rpc)) j[k] = v;
  return j;
}

}  // namespace

std::string SyntheticAoiOptions::validate() const {
  std::ostringstream e;
  if (out_dir.empty())
    e << "out_dir must be given";
  else if (size < 64 || size > 50000)
    e << "size " << size << " must lie in [64, 50000] pixels";
  else if (images < 2 || images > 40)
    e << "images " << images << " must lie in [2, 40]";
  else if (!(gsd_m >= 0.1 && gsd_m <= 5))
    e << "gsd " << gsd_m << " must lie in [0.1, 5] m";
  else if (static_cast<double>(size) * gsd_m < 16)
    e << "size x gsd (" << static_cast<double>(size) * gsd_m << " m) must be at least 16 m";
  else if (!(centre_lat_deg > -70 && centre_lat_deg < 70) || !std::isfinite(centre_lon_deg))
    e << "centre (" << centre_lon_deg << ", " << centre_lat_deg << ") must have |lat| < 70";
  else if (!(lidar_noise_m >= 0 && lidar_noise_m <= 5))
    e << "lidar_noise_m " << lidar_noise_m << " must lie in [0, 5]";
  if (!e.str().empty()) return e.str();
  try {
    stream.validate();
  } catch (const InputError& err) {
    return err.message();
  }
  return {};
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

SyntheticAoiSummary write_synthetic_aoi(const SyntheticAoiOptions& options) {
  const Stopwatch timer;
  if (const std::string e = options.validate(); !e.empty()) fail_input("synthetic AOI: ", e);
  const fs::path dir = options.out_dir;
  std::error_code ec;
  for (const fs::path& d : {dir, dir / "images", dir / "truth", dir / ".work"}) {
    fs::create_directories(d, ec);
    if (ec) fail_input("synthetic AOI: cannot create '", d.string(), "': ", ec.message());
  }
  SyntheticAoiSummary summary;
  summary.size = options.size;
  summary.images = options.images;

  gs::SceneOptions so;
  so.seed = options.seed;
  so.gsd_m = options.gsd_m;
  so.centre_lon_deg = options.centre_lon_deg;
  so.centre_lat_deg = options.centre_lat_deg;
  const double aoi_m = static_cast<double>(options.size) * options.gsd_m;
  so.size_m = 1.3 * aoi_m;
  const gs::Scene scene(so);
  const Metadata grid = grid_metadata(scene);
  const double h_min = scene.summary().ground_min_m - 5.0, h_max = scene.summary().surface_max_m + 5.0;

  // The AOI square, centred on the grid.
  const double c = 0.5 * static_cast<double>(scene.width() - 1);
  const Eigen::Vector2d centre = scene.cell_to_grid(c, c);
  std::vector<Eigen::Vector2d> aoi_corners;
  for (const auto& [sx, sy] : {std::pair{-1, 1}, std::pair{1, 1}, std::pair{1, -1}, std::pair{-1, -1}})
    aoi_corners.push_back(scene.projection().to_geodetic(centre.x() + sx * 0.5 * aoi_m, centre.y() + sy * 0.5 * aoi_m));

  gs::Rng rng(gs::hash_coords(options.seed, 0xacc));
  const std::int64_t base_day =
      static_cast<std::int64_t>(gs::DateTime{2015, 1, 5, 0}.days_since_epoch()) + rng.integer(0, 20);
  json truth_images = json::array(), config_images = json::array();
  std::vector<double> days;
  for (int k = 0; k < options.images; ++k) {
    char id_buf[32];
    std::snprintf(id_buf, sizeof id_buf, "synth_%02d", k + 1);
    const std::string id = id_buf;
    // Pairs of dates 6-20 days apart, pairs spaced ~115 days: both close pairs
    // (< 25 days) and pairs 100-250 days apart exist.
    const std::int64_t day = base_day + (k / 2) * 115 + (k % 2) * rng.integer(6, 20) + rng.integer(0, 4);
    gs::DateTime when;
    civil_from_days(day, when.year, when.month, when.day);
    when.hour_utc = std::fmod(10.75 - options.centre_lon_deg / 15.0 + rng.uniform(-0.3, 0.3) + 48.0, 24.0);
    days.push_back(static_cast<double>(day) + when.hour_utc / 24.0);

    gs::PushbroomOptions po;
    po.target = gs::Geodetic{options.centre_lon_deg, options.centre_lat_deg, so.base_height_m};
    po.off_nadir_deg = rng.uniform(5.0, 30.0);
    po.satellite_azimuth_deg = rng.uniform(0.0, 360.0);
    po.heading_deg = 192.0 + rng.uniform(-3.0, 3.0);
    po.gsd_m = options.gsd_m;
    po.width = po.height = options.size;
    po.jitter = gs::default_jitter(gs::hash_coords(options.seed, 0x717, k));
    const gs::PushbroomCamera camera(po);

    gs::RenderOptions ro;
    ro.when = when;
    ro.noise_seed = gs::hash_coords(options.seed, 0x9015e, k);
    ChipInfo chip_info;
    chip_info.width = chip_info.height = options.size;
    chip_info.type = PixelType::U16;
    chip_info.block_width = options.stream.tile_width;
    chip_info.block_height = options.stream.tile_height;
    auto chip = ChipFile::create(dir / ".work" / (id + ".chip"), chip_info);
    const gs::SceneRaster dsm(scene, gs::SceneBand::Dsm);
    const Stopwatch render;
    const gs::RenderSummary rendered = gs::render_image(scene, dsm, camera, ro, *chip, options.stream);
    summary.render_seconds += render.seconds();

    const geometry::GroundBox box = geometry::ground_box_of_image(
        [&](double x, double y, double h) {
          const gs::Geodetic g = camera.localize(x, y, h);
          return Eigen::Vector2d(g.lon_deg, g.lat_deg);
        },
        camera.width(), camera.height(), h_min, h_max);
    const geometry::RpcFit fit = geometry::fit_rpc(
        [&](double lon, double lat, double h) { return camera.project(lon, lat, h); }, box);
    summary.worst_fit_rms_px = std::max(summary.worst_fit_rms_px, fit.summary.check_rms_px);
    summary.worst_fit_max_px = std::max(summary.worst_fit_max_px, fit.summary.check_max_px);
    const double bias_x = rng.uniform(-4.0, 4.0), bias_y = rng.uniform(-4.0, 4.0);
    const geometry::RpcModel written = geometry::apply_bias(fit.rpc, bias_x, bias_y);

    raster::GeoTiffOptions tiff;
    tiff.threads = std::max(1, options.stream.threads);
    for (const auto& [key, value] : geometry::rpc_to_metadata(written)) tiff.metadata.emplace_back(raster::kRpcPrefix + key, value);
    const fs::path image_path = dir / "images" / (id + ".tif");
    raster::export_geotiff(*chip, image_path, tiff);
    summary.files.push_back(image_path);

    const gs::Geodetic target{options.centre_lon_deg, options.centre_lat_deg, so.base_height_m};
    const gs::PushbroomCamera::ViewAngles view = camera.view_angles(target);
    std::vector<Eigen::Vector2d> image_corners;
    for (const auto& [x, y] : {std::pair{0.0, 0.0}, std::pair{double(options.size - 1), 0.0},
                               std::pair{double(options.size - 1), double(options.size - 1)},
                               std::pair{0.0, double(options.size - 1)}}) {
      const gs::Geodetic g = camera.localize(x, y, so.base_height_m);
      image_corners.emplace_back(g.lon_deg, g.lat_deg);
    }
    const fs::path imd_path = dir / "images" / (id + ".IMD");
    write_text(imd_path, imd_text(id, when, rendered.sun, view, camera, image_corners));
    summary.files.push_back(imd_path);

    json jitter = json::array();
    for (const gs::JitterTerm& t : po.jitter)
      jitter.push_back({{"axis", t.axis == gs::JitterAxis::Roll ? "roll" : t.axis == gs::JitterAxis::Pitch ? "pitch" : "yaw"},
                        {"amplitude_urad", t.amplitude_urad},
                        {"frequency_hz", t.frequency_hz},
                        {"phase_rad", t.phase_rad}});
    truth_images.push_back({
        {"id", id},
        {"acquisition_time", when.iso8601()},
        {"day", days.back()},
        {"sun_azimuth_deg", rendered.sun.azimuth_deg},
        {"sun_elevation_deg", rendered.sun.elevation_deg},
        {"leaf_on", rendered.leaf_on},
        {"shadowed_share", static_cast<double>(rendered.shadowed) / static_cast<double>(rendered.pixels)},
        {"injected_bias_px", {{"dx", bias_x}, {"dy", bias_y}}},
        {"rpc_fit", {{"fit_points", fit.summary.fit_points}, {"check_points", fit.summary.check_points},
                     {"fit_rms_px", fit.summary.fit_rms_px}, {"fit_max_px", fit.summary.fit_max_px},
                     {"check_rms_px", fit.summary.check_rms_px}, {"check_max_px", fit.summary.check_max_px}}},
        {"true_rpc", rpc_json(fit.rpc)},
        {"camera", {{"altitude_m", po.altitude_m}, {"ground_speed_mps", po.ground_speed_mps},
                    {"heading_deg", po.heading_deg}, {"off_nadir_deg", po.off_nadir_deg},
                    {"satellite_azimuth_deg", po.satellite_azimuth_deg}, {"gsd_m", po.gsd_m},
                    {"focal_px", camera.focal_px()}, {"line_period_s", camera.line_period_s()},
                    {"satellite_elevation_deg", view.satellite_elevation_deg}, {"jitter", jitter}}},
    });
    config_images.push_back({{"id", id}, {"image", "images/" + id + ".tif"}, {"imd", "images/" + id + ".IMD"}});
    // chip is destroyed uncommitted: its temporary file goes with it.
  }
  fs::remove_all(dir / ".work", ec);

  json pairs = json::array();
  for (int a = 0; a < options.images; ++a)
    for (int b = a + 1; b < options.images; ++b)
      pairs.push_back({{"a", truth_images[a]["id"]}, {"b", truth_images[b]["id"]},
                       {"days_apart", std::abs(days[b] - days[a])}});

  // LiDAR with a known shift.
  // About a metre horizontally in a random direction, half a metre to a metre vertically.
  const double shift = rng.uniform(0.8, 1.2), shift_angle = rng.uniform(0.0, 2.0 * std::numbers::pi);
  const double lidar_dx = shift * std::cos(shift_angle), lidar_dy = shift * std::sin(shift_angle);
  const double lidar_dz = rng.uniform(0.5, 1.0) * (rng.chance(0.5) ? 1.0 : -1.0);
  const LidarRaster lidar(scene, lidar_dx, lidar_dy, lidar_dz, options.lidar_noise_m, gs::hash_coords(options.seed, 0x11da));
  raster::GeoTiffOptions grid_tiff;
  grid_tiff.metadata = grid;
  grid_tiff.threads = std::max(1, options.stream.threads);
  raster::export_geotiff(lidar, dir / "lidar.tif", grid_tiff);
  summary.files.push_back(dir / "lidar.tif");
  raster::export_geotiff(gs::SceneRaster(scene, gs::SceneBand::Dsm), dir / "truth" / "dsm.tif", grid_tiff);
  summary.files.push_back(dir / "truth" / "dsm.tif");
  raster::export_geotiff(gs::SceneRaster(scene, gs::SceneBand::Labels), dir / "truth" / "labels.tif", grid_tiff);
  summary.files.push_back(dir / "truth" / "labels.tif");

  // KML of the AOI.
  std::ostringstream kml;
  kml.precision(12);
  kml << "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<kml xmlns=\"http://www.opengis.net/kml/2.2\">\n"
      << "<Placemark><name>synthetic AOI seed " << options.seed << "</name><Polygon><outerBoundaryIs><LinearRing><coordinates>\n";
  for (int k = 0; k <= 4; ++k) kml << aoi_corners[k % 4].x() << "," << aoi_corners[k % 4].y() << ",0\n";
  kml << "</coordinates></LinearRing></outerBoundaryIs></Polygon></Placemark>\n</kml>\n";
  write_text(dir / "aoi.kml", kml.str());
  summary.files.push_back(dir / "aoi.kml");

  const auto& ss = scene.summary();
  json truth = {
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
      {"lidar_shift_m", {{"dx", lidar_dx}, {"dy", lidar_dy}, {"dz", lidar_dz}}},
      {"lidar_noise_m", options.lidar_noise_m},
      {"bias_convention", "written RPC(lon, lat, h) = true projection + (dx, dy) pixels"},
      {"lidar_convention", "lidar(E, N) = true DSM(E - dx, N - dy) + dz"},
      {"images", truth_images},
      {"pairs", pairs},
  };
  write_text(dir / "truth" / "truth.json", truth.dump(2) + "\n");
  summary.files.push_back(dir / "truth" / "truth.json");

  json aoi_corner_list = json::array();
  for (const auto& p : aoi_corners) aoi_corner_list.push_back({p.x(), p.y()});
  json config = {
      {"name", "synthetic AOI (seed " + std::to_string(options.seed) + ")"},
      {"images", config_images},
      {"aoi_kml", "aoi.kml"},
      {"aoi_lonlat", aoi_corner_list},
      {"lidar", "lidar.tif"},
      {"height_range_m", {h_min, h_max}},
      {"utm_epsg", scene.projection().zone().epsg()},
      {"gsd_m", options.gsd_m},
      {"truth", "truth/truth.json"},
  };
  write_text(dir / "aoi.json", config.dump(2) + "\n");
  summary.files.push_back(dir / "aoi.json");
  summary.seconds = timer.seconds();
  return summary;
}

}  // namespace tessera::stereo
