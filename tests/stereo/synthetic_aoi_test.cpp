// write_synthetic_aoi(): the files of a small synthetic AOI, read back
// through the project's own readers: biased RPCs that the truth explains,
// the LiDAR's known shift, the schedule's pairs, determinism for a seed.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "tessera/core/error.hpp"
#include "tessera/geometry/rpc.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "tessera/stereo/synthetic_aoi.hpp"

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

TEST(SyntheticAoi, BadOptionsAreInputErrors) {
  SyntheticAoiOptions o;
  EXPECT_THROW(write_synthetic_aoi(o), InputError);  // no out_dir
  o.out_dir = fresh_dir("synth_aoi_bad");
  o.images = 1;
  EXPECT_NE(o.validate().find("images"), std::string::npos);
  EXPECT_THROW(write_synthetic_aoi(o), InputError);
}

}  // namespace
}  // namespace tessera::stereo
