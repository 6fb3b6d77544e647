// write_synthetic_aoi(): the files of a small synthetic AOI, read back
// through the project's own readers: biased RPCs that the truth explains,
// the LiDAR's known shift, the schedule's pairs, determinism for a seed.
// Its steps one by one (synthetic_aoi_steps): the acquisition schedule, the
// AOI frame, the IMD text, the KML and aoi.json, the LiDAR's shift, noise and
// gaps.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "tessera/core/error.hpp"
#include "tessera/geometry/crs.hpp"
#include "tessera/geometry/raycast.hpp"
#include "tessera/geometry/rpc.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "tessera/stereo/synthetic_aoi.hpp"
#include "input_error.hpp"

namespace tessera::stereo {
namespace {

namespace fs = std::filesystem;

fs::path fresh_dir(const std::string& name) {
  const fs::path d = fs::path(TESSERA_BINARY_DIR) / "test_output" / name;
  fs::remove_all(d);
  return d;
}

SyntheticAoiOptions small(const fs::path& dir, std::uint64_t seed) {
  SyntheticAoiOptions o;
  o.out_dir = dir;
  o.size = 256;
  o.images = 4;
  o.seed = seed;
  o.stream.threads = 2;
  o.stream.tile_width = o.stream.tile_height = 128;
  return o;
}

TEST(SyntheticAoi, WritesTheLayoutWithTruthThatExplainsIt) {
  const fs::path dir = fresh_dir("synth_aoi_a");
  const SyntheticAoiSummary s = write_synthetic_aoi(small(dir, 4));
  std::printf("%s\n", s.brief().c_str());
  for (const char* f : {"aoi.json", "aoi.kml", "lidar.tif", "truth/dsm.tif", "truth/labels.tif", "truth/truth.json",
                        "images/synth_01.tif", "images/synth_01.IMD", "images/synth_04.tif"})
    EXPECT_TRUE(fs::exists(dir / f)) << f;
  EXPECT_FALSE(fs::exists(dir / ".work"));

  std::ifstream in(dir / "truth" / "truth.json");
  const nlohmann::json truth = nlohmann::json::parse(in);
  ASSERT_EQ(truth["images"].size(), 4u);
  // Close pairs and pairs 100-250 days apart both exist.
  bool close = false, far = false;
  for (const auto& p : truth["pairs"]) {
    const double d = p["days_apart"];
    close = close || d < 25;
    far = far || (d >= 100 && d <= 250);
  }
  EXPECT_TRUE(close);
  EXPECT_TRUE(far);

  // Each image's RPC = the true RPC shifted by the recorded bias.
  for (const auto& img : truth["images"]) {
    const geometry::RpcModel written = geometry::read_rpc(dir / "images" / (img["id"].get<std::string>() + ".tif"));
    Metadata md;
    for (const auto& [k, v] : img["true_rpc"].items()) md.emplace_back(k, v.get<std::string>());
    const geometry::RpcModel true_rpc = geometry::rpc_from_metadata(md, "truth.json");
    const double lon = true_rpc.lon_off, lat = true_rpc.lat_off, h = true_rpc.height_off;
    const Eigen::Vector2d d = written.project(lon, lat, h) - true_rpc.project(lon, lat, h);
    EXPECT_NEAR(d.x(), img["injected_bias_px"]["dx"].get<double>(), 1e-6);
    EXPECT_NEAR(d.y(), img["injected_bias_px"]["dy"].get<double>(), 1e-6);
    const double bias = std::hypot(d.x(), d.y());
    EXPECT_LT(bias, 5.7);  // |dx|, |dy| <= 4
    EXPECT_LT(img["rpc_fit"]["check_rms_px"].get<double>(), 0.01);
    EXPECT_LT(img["rpc_fit"]["check_max_px"].get<double>(), 0.05);
  }

  // The LiDAR is the DSM shifted: lidar(E, N) = dsm(E - dx, N - dy) + dz, on
  // the same grid; compare at cells where the DSM is locally flat.
  const Image<float> dsm = raster::read_image<float>(dir / "truth" / "dsm.tif");
  const Image<float> lidar = raster::read_image<float>(dir / "lidar.tif");
  ASSERT_EQ(dsm.width(), lidar.width());
  const double gsd = truth["gsd_m"];
  const double dx = truth["lidar_shift_m"]["dx"], dy = truth["lidar_shift_m"]["dy"], dz = truth["lidar_shift_m"]["dz"];
  EXPECT_GT(std::hypot(dx, dy), 0.79);
  EXPECT_LT(std::hypot(dx, dy), 1.21);
  double sum = 0, sum2 = 0;
  i64 n = 0, water = 0;
  for (i64 y = 10; y < dsm.height() - 10; ++y)
    for (i64 x = 10; x < dsm.width() - 10; ++x) {
      if (std::isnan(lidar(x, y))) {
        ++water;
        continue;
      }
      // The DSM cell the LiDAR cell looks at (row y grows southward).
      const i64 sx = x - static_cast<i64>(std::lround(dx / gsd)), sy = y + static_cast<i64>(std::lround(dy / gsd));
      float lo = dsm(sx, sy), hi = lo;
      for (i64 v = -3; v <= 3; ++v)
        for (i64 u = -3; u <= 3; ++u) lo = std::min(lo, dsm(sx + u, sy + v)), hi = std::max(hi, dsm(sx + u, sy + v));
      if (hi - lo > 0.02) continue;
      const double r = lidar(x, y) - dsm(sx, sy) - dz;
      sum += r, sum2 += r * r, ++n;
    }
  ASSERT_GT(n, 1000);
  const double mean = sum / static_cast<double>(n), sd = std::sqrt(sum2 / static_cast<double>(n) - mean * mean);
  std::printf("lidar - shifted dsm - dz over %lld flat cells: mean %.4f m, sd %.4f m; %lld water gaps\n",
              static_cast<long long>(n), mean, sd, static_cast<long long>(water));
  EXPECT_NEAR(mean, 0.0, 0.01);
  EXPECT_NEAR(sd, 0.05, 0.01);

  // truth/points_<id>.tif: every pixel's surface point lies on the true DSM
  // and projects back onto that pixel through the true RPC (within its fit).
  const geometry::Dsm true_dsm = geometry::read_dsm(dir / "truth" / "dsm.tif");
  const geometry::UtmProjection utm(true_dsm.zone);
  for (const auto& img : truth["images"]) {
    const std::string id = img["id"];
    const fs::path points_path = dir / "truth" / ("points_" + id + ".tif");
    ASSERT_TRUE(fs::exists(points_path)) << points_path;
    const Image<double> e = raster::read_image<double>(points_path, 0), nn = raster::read_image<double>(points_path, 1),
                        h = raster::read_image<double>(points_path, 2);
    ASSERT_EQ(e.width(), 256);
    Metadata md;
    for (const auto& [k, v] : img["true_rpc"].items()) md.emplace_back(k, v.get<std::string>());
    const geometry::RpcModel true_rpc = geometry::rpc_from_metadata(md, "truth.json");
    double worst_px = 0, worst_flat_h = 0;
    i64 missing = 0, flat = 0;
    for (i64 y = 0; y < 256; y += 3)
      for (i64 x = 0; x < 256; x += 3) {
        if (std::isnan(e(x, y))) {
          ++missing;
          continue;
        }
        const Eigen::Vector2d ll = utm.to_geodetic(e(x, y), nn(x, y));
        const Eigen::Vector2d p = true_rpc.project(ll.x(), ll.y(), h(x, y));
        worst_px = std::max(worst_px, std::hypot(p.x() - static_cast<double>(x), p.y() - static_cast<double>(y)));
        // On the surface: compare where the DSM is flat within 2 cells (walls make the
        // bilinear height ambiguous).
        double lo = 1e9, hi = -1e9;
        for (int v = -2; v <= 2; ++v)
          for (int u = -2; u <= 2; ++u) {
            const double z = true_dsm.sample(e(x, y) + u * gsd, nn(x, y) + v * gsd);
            lo = std::min(lo, z), hi = std::max(hi, z);
          }
        if (!(hi - lo < 0.05)) continue;
        ++flat;
        worst_flat_h = std::max(worst_flat_h, std::abs(h(x, y) - true_dsm.sample(e(x, y), nn(x, y))));
      }
    std::printf("%s points: back-projection within %.1e px, height on flat DSM within %.1e m (%lld flat, %lld none)\n",
                id.c_str(), worst_px, worst_flat_h, static_cast<long long>(flat), static_cast<long long>(missing));
    EXPECT_EQ(missing, 0);  // the scene is wider than every image's footprint
    EXPECT_LT(worst_px, 0.05);
    EXPECT_GT(flat, 2000);
    EXPECT_LT(worst_flat_h, 0.005);
  }
}

TEST(SyntheticAoi, DeterministicForASeed) {
  const fs::path a = fresh_dir("synth_aoi_b1"), b = fresh_dir("synth_aoi_b2");
  SyntheticAoiOptions oa = small(a, 9), ob = small(b, 9);
  oa.images = ob.images = 2;
  oa.size = ob.size = 128;
  ob.stream.threads = 1;
  ob.stream.tile_width = ob.stream.tile_height = 100;
  write_synthetic_aoi(oa);
  write_synthetic_aoi(ob);
  for (const char* f : {"images/synth_01.tif", "images/synth_02.tif", "truth/dsm.tif"}) {
    if (std::string(f).find("images") != std::string::npos) {
      const Image<std::uint16_t> ia = raster::read_image<std::uint16_t>(a / f), ib = raster::read_image<std::uint16_t>(b / f);
      ASSERT_EQ(ia.width(), ib.width());
      EXPECT_EQ(std::memcmp(ia.data(), ib.data(), static_cast<std::size_t>(ia.rect().area()) * 2), 0) << f;
    } else {
      const Image<float> da = raster::read_image<float>(a / f), db = raster::read_image<float>(b / f);
      EXPECT_EQ(std::memcmp(da.data(), db.data(), static_cast<std::size_t>(da.rect().area()) * 4), 0) << f;
    }
  }
  std::ifstream ja(a / "truth" / "truth.json"), jb(b / "truth" / "truth.json");
  EXPECT_EQ(nlohmann::json::parse(ja), nlohmann::json::parse(jb));
}

TEST(SyntheticAoi, NoBiasWritesTheTrueRpcsAndTheSameScene) {
  const fs::path a = fresh_dir("synth_aoi_c1"), b = fresh_dir("synth_aoi_c2");
  SyntheticAoiOptions oa = small(a, 5), ob = small(b, 5);
  oa.images = ob.images = 2;
  oa.size = ob.size = 128;
  ob.inject_bias = false;
  write_synthetic_aoi(oa);
  write_synthetic_aoi(ob);
  std::ifstream ja(a / "truth" / "truth.json"), jb(b / "truth" / "truth.json");
  const nlohmann::json biased = nlohmann::json::parse(ja), unbiased = nlohmann::json::parse(jb);
  EXPECT_TRUE(biased["biases_injected"].get<bool>());
  EXPECT_FALSE(unbiased["biases_injected"].get<bool>());
  EXPECT_EQ(biased["lidar_shift_m"], unbiased["lidar_shift_m"]);  // the same draws elsewhere
  for (std::size_t i = 0; i < 2; ++i) {
    const auto& img = unbiased["images"][i];
    EXPECT_EQ(img["injected_bias_px"]["dx"].get<double>(), 0.0);
    EXPECT_EQ(img["injected_bias_px"]["dy"].get<double>(), 0.0);
    EXPECT_GT(std::abs(biased["images"][i]["injected_bias_px"]["dx"].get<double>()), 0.0);
    EXPECT_EQ(img["true_rpc"], biased["images"][i]["true_rpc"]);
    const geometry::RpcModel written = geometry::read_rpc(b / "images" / (img["id"].get<std::string>() + ".tif"));
    Metadata md;
    for (const auto& [k, v] : img["true_rpc"].items()) md.emplace_back(k, v.get<std::string>());
    const geometry::RpcModel true_rpc = geometry::rpc_from_metadata(md, "truth.json");
    const Eigen::Vector2d d = written.project(true_rpc.lon_off, true_rpc.lat_off, true_rpc.height_off) -
                              true_rpc.project(true_rpc.lon_off, true_rpc.lat_off, true_rpc.height_off);
    EXPECT_LT(d.norm(), 1e-6);
  }
}

using testing::input_error;

TEST(SyntheticAoi, BadOptionsAreInputErrors) {
  SyntheticAoiOptions o;
  EXPECT_EQ(input_error([&] { write_synthetic_aoi(o); }),
            "synthetic AOI option out_dir is empty: must name the output folder");
  o.out_dir = fresh_dir("synth_aoi_bad");
  o.images = 1;
  EXPECT_EQ(input_error([&] { o.validate(); }), "synthetic AOI option images = 1: must lie in [2, 60]");
  EXPECT_THROW(write_synthetic_aoi(o), InputError);
  EXPECT_FALSE(fs::exists(o.out_dir));  // validated before anything is written
  o.images = 2;
  o.size = 20;
  EXPECT_EQ(input_error([&] { o.validate(); }), "synthetic AOI option size = 20: must lie in [64, 50000] pixels");
  o.size = 100;
  o.gsd_m = 0.1;
  EXPECT_EQ(input_error([&] { o.validate(); }),
            "synthetic AOI options size x gsd_m = 100 x 0.1 = 10 m: the AOI must be at least 16 m on a side");
  o.gsd_m = 0.3;
  o.stream.threads = -1;  // the stream's options are validated too
  EXPECT_EQ(input_error([&] { o.validate(); }), "stream option threads = -1: must be >= 0 (0 = all cores)");
  o.stream.threads = 0;
  EXPECT_EQ(input_error([&] { o.validate(); }), "");
}


// ---- The steps, one by one --------------------------------------------

using namespace synthetic_aoi_steps;

TEST(SyntheticAoiSteps, DayNumbersRoundTripThroughCivilDates) {
  for (std::int64_t day = -800; day < 40000; day += 13) {
    const geometry::synth::DateTime d = date_of_day(day);
    EXPECT_EQ(d.days_since_epoch(), static_cast<double>(day)) << d.iso8601();
  }
  const geometry::synth::DateTime leap = date_of_day(16860);
  EXPECT_EQ(leap.year, 2016);
  EXPECT_EQ(leap.month, 2);
  EXPECT_EQ(leap.day, 29);
}

TEST(SyntheticAoiSteps, AcquisitionsComeInClosePairsSpacedBySeasonsAtMidMorning) {
  geometry::synth::Rng rng(42);
  const double lon = -81.66;
  const std::int64_t base = 16440;
  std::vector<Acquisition> a;
  for (int k = 0; k < 40; ++k) a.push_back(acquisition(rng, base, k, lon));
  for (int k = 0; k < 40; ++k) {
    EXPECT_NEAR(a[k].day, a[k].when.days_since_epoch(), 1e-9);
    // 10:45 local solar time +- 0.3 h.
    const double solar = std::fmod(a[k].when.hour_utc + lon / 15.0 + 24.0, 24.0);
    EXPECT_GT(solar, 10.45 - 1e-9);
    EXPECT_LT(solar, 11.05 + 1e-9);
    // The pairs: the second image 6 to 20 days after the first, each date jittered 0 to 4 days.
    if (k % 2 == 1) {
      const double apart = a[k].day - a[k - 1].day;
      EXPECT_GT(apart, 1.9);
      EXPECT_LT(apart, 24.1);  // a close pair (< 25 days)
    }
    if (k >= 2 && k % 2 == 0) {
      const double apart = a[k].day - a[k - 2].day;
      EXPECT_GT(apart, 110.9);
      EXPECT_LT(apart, 119.1);  // pairs of pairs 100 to 250 days apart
    }
  }
}

geometry::synth::SceneOptions small_scene() {
  geometry::synth::SceneOptions so;
  so.seed = 5;
  so.size_m = 120;  // 400 x 400 cells at 0.3 m
  return so;
}

TEST(SyntheticAoiSteps, AoiFrameIsTheSquareAroundTheGridCentre) {
  const geometry::synth::Scene scene(small_scene());
  const AoiFrame frame = aoi_frame(scene, 90.0);
  ASSERT_EQ(frame.corners_lonlat.size(), 4u);
  const double c = 0.5 * static_cast<double>(scene.width() - 1);
  const Eigen::Vector2d centre = scene.cell_to_grid(c, c);
  const Eigen::Vector2d expected[] = {{-45, 45}, {45, 45}, {45, -45}, {-45, -45}};  // NW, NE, SE, SW (m)
  for (int k = 0; k < 4; ++k) {
    const Eigen::Vector2d en = scene.projection().to_grid(frame.corners_lonlat[k].x(), frame.corners_lonlat[k].y());
    EXPECT_LT((en - centre - expected[k]).norm(), 1e-6) << k;
  }
  EXPECT_EQ(frame.h_min, scene.summary().ground_min_m - 5.0);
  EXPECT_EQ(frame.h_max, scene.summary().surface_max_m + 5.0);
  EXPECT_EQ(frame.utm_epsg, 32617);  // Jacksonville: UTM 17N
}

TEST(SyntheticAoiSteps, KmlIsTheClosedAoiRing) {
  AoiFrame frame;
  frame.corners_lonlat = {{-81.7, 30.4}, {-81.6, 30.4}, {-81.6, 30.3}, {-81.7, 30.3}};
  const std::string kml = kml_text(12, frame);
  EXPECT_NE(kml.find("<name>synthetic AOI seed 12</name>"), std::string::npos);
  const std::size_t a = kml.find("<coordinates>\n") + 14, b = kml.find("</coordinates>");
  std::istringstream in(kml.substr(a, b - a));
  std::vector<Eigen::Vector3d> ring;
  for (std::string line; std::getline(in, line);) {
    Eigen::Vector3d p;
    ASSERT_EQ(std::sscanf(line.c_str(), "%lf,%lf,%lf", &p.x(), &p.y(), &p.z()), 3) << line;
    ring.push_back(p);
  }
  ASSERT_EQ(ring.size(), 5u);
  for (int k = 0; k < 5; ++k) {
    EXPECT_NEAR(ring[k].x(), frame.corners_lonlat[k % 4].x(), 1e-10);
    EXPECT_NEAR(ring[k].y(), frame.corners_lonlat[k % 4].y(), 1e-10);
    EXPECT_EQ(ring[k].z(), 0.0);
  }
}

TEST(SyntheticAoiSteps, AoiConfigurationNamesTheFilesAndTheFrame) {
  SyntheticAoiOptions o;
  o.seed = 31;
  o.gsd_m = 0.5;
  AoiFrame frame;
  frame.corners_lonlat = {{-81.7, 30.4}, {-81.6, 30.4}, {-81.6, 30.3}, {-81.7, 30.3}};
  frame.h_min = -40.5;
  frame.h_max = 42.25;
  frame.utm_epsg = 32617;
  const std::string text = aoi_config_text(o, frame, {"synth_01", "synth_02", "synth_03"});
  ASSERT_EQ(text.back(), '\n');
  const nlohmann::json c = nlohmann::json::parse(text);
  EXPECT_EQ(c["name"], "synthetic AOI (seed 31)");
  ASSERT_EQ(c["images"].size(), 3u);
  EXPECT_EQ(c["images"][1]["id"], "synth_02");
  EXPECT_EQ(c["images"][1]["image"], "images/synth_02.tif");
  EXPECT_EQ(c["images"][1]["imd"], "images/synth_02.IMD");
  EXPECT_EQ(c["aoi_kml"], "aoi.kml");
  EXPECT_EQ(c["lidar"], "lidar.tif");
  EXPECT_EQ(c["truth"], "truth/truth.json");
  EXPECT_EQ(c["height_range_m"], nlohmann::json::array({-40.5, 42.25}));
  EXPECT_EQ(c["utm_epsg"], 32617);
  EXPECT_EQ(c["gsd_m"], 0.5);
  ASSERT_EQ(c["aoi_lonlat"].size(), 4u);
  EXPECT_EQ(c["aoi_lonlat"][2], nlohmann::json::array({-81.6, 30.3}));
}

// The "key = value;" items of an IMD text, with their group ("BAND_P.absCalFactor").
std::map<std::string, std::string> imd_items(const std::string& text) {
  std::map<std::string, std::string> items;
  std::istringstream in(text);
  std::string group;
  for (std::string line; std::getline(in, line);) {
    const std::size_t start = line.find_first_not_of('\t');
    const std::size_t eq = line.find(" = ");
    if (eq == std::string::npos) continue;
    const std::string key = line.substr(start, eq - start);
    std::string value = line.substr(eq + 3);
    if (key == "BEGIN_GROUP") group = value + ".";
    if (key == "END_GROUP") group.clear();
    if (!value.empty() && value.back() == ';') value.pop_back();
    items[group + key] = value;
  }
  return items;
}

TEST(SyntheticAoiSteps, ImdRecordsTheCameraTheSunAndACalibrationToAlbedo) {
  namespace gs = geometry::synth;
  gs::PushbroomOptions po;
  po.target = gs::Geodetic{-81.66, 30.32, -25};
  po.width = 120;
  po.height = 90;
  po.off_nadir_deg = 17;
  po.satellite_azimuth_deg = 200;
  const gs::PushbroomCamera camera(po);
  const gs::DateTime when{2015, 3, 7, 16.25};
  const gs::SunPosition sun = sun_position(when, -81.66, 30.32);
  const gs::PushbroomCamera::ViewAngles view = camera.view_angles(po.target);
  const std::vector<Eigen::Vector2d> corners = {{-81.7, 30.4}, {-81.6, 30.4}, {-81.6, 30.3}, {-81.7, 30.3}};
  const std::string text = imd_text("synth_07", when, sun, view, camera, corners);
  EXPECT_EQ(text.substr(text.size() - 5), "END;\n");
  const auto items = imd_items(text);
  EXPECT_EQ(items.at("productCatalogId"), "\"synth_07\"");
  EXPECT_EQ(items.at("generationTime"), when.iso8601());
  EXPECT_EQ(items.at("numRows"), "90");
  EXPECT_EQ(items.at("numColumns"), "120");
  EXPECT_EQ(items.at("bandId"), "\"P\"");
  EXPECT_EQ(items.at("IMAGE_1.satId"), "\"WV03\"");
  EXPECT_NEAR(std::stod(items.at("BAND_P.ULLon")), -81.7, 1e-9);
  EXPECT_NEAR(std::stod(items.at("BAND_P.LRLat")), 30.3, 1e-9);
  EXPECT_NEAR(std::stod(items.at("IMAGE_1.meanSunEl")), sun.elevation_deg, 1e-7);
  EXPECT_NEAR(std::stod(items.at("IMAGE_1.meanSunAz")), sun.azimuth_deg, 1e-7);
  EXPECT_NEAR(std::stod(items.at("IMAGE_1.meanSatEl")), view.satellite_elevation_deg, 1e-7);
  EXPECT_NEAR(std::stod(items.at("IMAGE_1.meanOffNadirViewAngle")), view.off_nadir_deg, 1e-7);
  EXPECT_NEAR(std::stod(items.at("IMAGE_1.avgLineRate")) * camera.line_period_s(), 1.0, 1e-9);
  // The first line is read line_time(0) (negative) before the image's centre time.
  const gs::DateTime first{2015, 3, 7, 16.25 + camera.line_time(0) / 3600.0};
  EXPECT_EQ(items.at("IMAGE_1.firstLineTime"), first.iso8601());
  // DigitalGlobe's radiometry: L = gain x absCalFactor x DN / effectiveBandwidth,
  // reflectance = pi L d^2 / (Esun cos(zenith)); with WorldView-3's pan gain
  // (0.950, the 2016v0 calibration) and Esun (1574.41), the renderer's 2200 DN
  // of a unit albedo facing the sun (d = 1 AU, offset aside) is reflectance 1.
  const double abs_cal = std::stod(items.at("BAND_P.absCalFactor"));
  const double bandwidth = std::stod(items.at("BAND_P.effectiveBandwidth"));
  EXPECT_NEAR(std::numbers::pi * 0.950 * abs_cal * 2200.0 / bandwidth / 1574.41, 1.0, 1e-8);
}

TEST(SyntheticAoiSteps, LidarIsTheShiftedSurfaceWithNoiseAndWaterGaps) {
  namespace gs = geometry::synth;
  // The shift: about a metre horizontally, half a metre to a metre up or down.
  int up = 0;
  for (std::uint64_t seed = 0; seed < 200; ++seed) {
    gs::Rng rng(seed);
    const LidarShift s = draw_lidar_shift(rng);
    EXPECT_GE(std::hypot(s.dx, s.dy), 0.8);
    EXPECT_LE(std::hypot(s.dx, s.dy), 1.2);
    EXPECT_GE(std::abs(s.dz), 0.5);
    EXPECT_LE(std::abs(s.dz), 1.0);
    up += s.dz > 0 ? 1 : 0;
  }
  EXPECT_GT(up, 70);
  EXPECT_LT(up, 130);

  const gs::Scene scene(small_scene());
  const LidarShift shift{0.7, -0.4, 0.6};
  const Rect window{37, 51, 300, 280};
  // Without noise: exactly the surface at (E - dx, N - dy), plus dz; NaN over water.
  const SyntheticLidar exact(scene, shift, 0.0, 3);
  EXPECT_EQ(exact.info().width, scene.width());
  EXPECT_EQ(exact.info().type, PixelType::F32);
  Image<float> a(window);
  exact.read(0, window, AnyView::of(a.view()));
  i64 water = 0;
  for (i64 y = window.y; y < window.bottom(); ++y)
    for (i64 x = window.x; x < window.right(); ++x) {
      const Eigen::Vector2d en = scene.cell_to_grid(static_cast<double>(x), static_cast<double>(y));
      const gs::SurfaceSample s = scene.sample(en.x() - shift.dx, en.y() - shift.dy, false);
      if (s.label == gs::Label::Water) {
        EXPECT_TRUE(std::isnan(a(x, y)));
        ++water;
      } else {
        ASSERT_EQ(a(x, y), static_cast<float>(s.height + shift.dz)) << x << ", " << y;
      }
    }
  EXPECT_GT(water, 100);  // the lake is in the window

  // With noise: Gaussian of sigma, the same in any window.
  const SyntheticLidar noisy(scene, shift, 0.05, 3);
  Image<float> b(window), c(Rect{100, 100, 50, 60});
  noisy.read(0, window, AnyView::of(b.view()));
  noisy.read(0, c.rect(), AnyView::of(c.view()));
  double sum = 0, sum2 = 0;
  i64 n = 0;
  for (i64 y = window.y; y < window.bottom(); ++y)
    for (i64 x = window.x; x < window.right(); ++x) {
      if (std::isnan(a(x, y))) {
        EXPECT_TRUE(std::isnan(b(x, y)));
        continue;
      }
      const double r = static_cast<double>(b(x, y)) - a(x, y);
      sum += r, sum2 += r * r, ++n;
      if (c.rect().contains(x, y)) {
        ASSERT_EQ(c(x, y), b(x, y));
      }
    }
  const double mean = sum / static_cast<double>(n), sd = std::sqrt(sum2 / static_cast<double>(n) - mean * mean);
  EXPECT_NEAR(mean, 0.0, 0.002);
  EXPECT_NEAR(sd, 0.05, 0.002);
}

}  // namespace
}  // namespace tessera::stereo
