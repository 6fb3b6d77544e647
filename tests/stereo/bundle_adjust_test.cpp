// The bundle adjustment of RPC biases (bundle_adjust.hpp) against truth:
//  * the synthetic AOI's injected biases: the corrected RPCs equal the true
//    ones up to the gauge tie points cannot see (one world translation t:
//    corrected_i(X) - true_i(X) = J_i t for every image), to 0.05 px;
//  * the real Pleiades pair: the RPC-based rectification row error, about
//    0.7 px with the shipped RPCs (their relative bias), falls below 0.2 px
//    with the corrected ones;
//  * the files it writes read back, and bad input is refused by name.
#include <gtest/gtest.h>

#include <Eigen/Dense>

#include <filesystem>
#include <fstream>
#include <iostream>

#include <nlohmann/json.hpp>

#include "cached_dir.hpp"
#include "temp_dir.hpp"
#include "rpc_jacobian.hpp"
#include "test_data.hpp"
#include "tessera/core/error.hpp"
#include "tessera/geometry/rpc.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "tessera/stereo/bundle_adjust.hpp"
#include "tessera/stereo/rectify.hpp"
#include "tessera/stereo/synthetic_aoi.hpp"

namespace tessera::stereo {
namespace {

namespace fs = std::filesystem;

struct BiasedAoi {
  fs::path dir;
  nlohmann::json truth, config;
  std::vector<AdjustImage> images;
};

const BiasedAoi& biased_aoi() {
  static const BiasedAoi* made = [] {
    auto* a = new BiasedAoi;
    a->dir = fs::path(TESSERA_BINARY_DIR) / "test_output" / "bundle_adjust_aoi";
    testing::cached_dir(a->dir, [a] {
      SyntheticAoiOptions so;
      so.out_dir = a->dir;
      so.size = 1000;
      so.images = 4;
      so.seed = 5;
      so.write_points = false;
      so.stream.threads = 2;
      write_synthetic_aoi(so);
    });
    a->truth = nlohmann::json::parse(std::ifstream(a->dir / "truth" / "truth.json"));
    a->config = nlohmann::json::parse(std::ifstream(a->dir / "aoi.json"));
    for (const auto& i : a->truth["images"]) {
      const std::string id = i["id"];
      const fs::path image = a->dir / "images" / (id + ".tif");
      a->images.push_back({id, image, geometry::read_rpc(image)});
    }
    return a;
  }();
  return *made;
}

BundleAdjustOptions options_for(const nlohmann::json& config) {
  BundleAdjustOptions o;
  o.height_min = config["height_range_m"][0];
  o.height_max = config["height_range_m"][1];
  o.threads = 2;
  return o;
}

// The largest |c_i - J_i t| over the images, t fitted by least squares: c_i
// the corrected RPC's constant offset from the true one (the injected bias
// plus the found one, since written = true + injected).
double gauge_free_error(const BiasedAoi& aoi, const BundleAdjustResult& r, Eigen::Vector3d& t) {
  const auto& centre = aoi.config["aoi_lonlat"];
  double lon = 0, lat = 0;
  for (const auto& c : centre) lon += c[0].get<double>() / double(centre.size()), lat += c[1].get<double>() / double(centre.size());
  const double h = 0.5 * (aoi.config["height_range_m"][0].get<double>() + aoi.config["height_range_m"][1].get<double>());
  const std::size_t n = aoi.images.size();
  Eigen::MatrixXd a(2 * n, 3);
  Eigen::VectorXd c(2 * n);
  for (std::size_t i = 0; i < n; ++i) {
    a.block<2, 3>(2 * static_cast<Eigen::Index>(i), 0) = testing::rpc_jacobian_enu(aoi.images[i].rpc, lon, lat, h);
    const auto& injected = aoi.truth["images"][i]["injected_bias_px"];
    c(2 * static_cast<Eigen::Index>(i)) = injected["dx"].get<double>() + r.images[i].dx;
    c(2 * static_cast<Eigen::Index>(i) + 1) = injected["dy"].get<double>() + r.images[i].dy;
  }
  t = a.colPivHouseholderQr().solve(c);
  const Eigen::VectorXd e = a * t - c;
  for (std::size_t i = 0; i < n; ++i)
    std::cout << "    " << aoi.images[i].id << ": bias error (" << e(2 * static_cast<Eigen::Index>(i)) << ", "
              << e(2 * static_cast<Eigen::Index>(i) + 1) << ") px, " << r.images[i].tracks << " tracks, after RMS "
              << r.images[i].after.rms_px << " px\n";
  return e.cwiseAbs().maxCoeff();
}

TEST(BundleAdjust, RecoversTheSyntheticBiasesUpToTheGauge) {
  const BiasedAoi& aoi = biased_aoi();
  ASSERT_TRUE(aoi.truth["biases_injected"].get<bool>());
  for (const AdjustGauge gauge : {AdjustGauge::Reference, AdjustGauge::ZeroMean}) {
    BundleAdjustOptions o = options_for(aoi.config);
    o.gauge = gauge;
    const BundleAdjustResult r = bundle_adjust(aoi.images, o);
    std::cout << r.brief() << "\n";
    Eigen::Vector3d t;
    const double error = gauge_free_error(aoi, r, t);
    std::cout << "  gauge " << geometry::to_string(gauge) << ": largest |bias error| " << error << " px after a world shift of ("
              << t.transpose() << ") m\n";
    EXPECT_LT(error, 0.05);
    ASSERT_EQ(r.images.size(), aoi.images.size());
    if (gauge == AdjustGauge::Reference) {
      EXPECT_EQ(r.images[0].dx, 0.0);
      EXPECT_EQ(r.images[0].dy, 0.0);
    } else {
      // The smallest biases of their gauge class: no world shift makes them smaller.
      Eigen::MatrixXd a(2 * r.images.size(), 3);
      Eigen::VectorXd b(a.rows());
      const auto& rpc = aoi.images[0].rpc;
      for (std::size_t i = 0; i < r.images.size(); ++i) {
        const auto k = 2 * static_cast<Eigen::Index>(i);
        a.block<2, 3>(k, 0) = testing::rpc_jacobian_enu(aoi.images[i].rpc, rpc.lon_off, rpc.lat_off, rpc.height_off);
        b(k) = r.images[i].dx, b(k + 1) = r.images[i].dy;
      }
      const Eigen::Vector3d shift = a.colPivHouseholderQr().solve(b);
      EXPECT_LT((a * shift).norm(), 0.01 * b.norm());
    }
    // Biases of a few pixels leave residuals of pixels; the corrected RPCs
    // agree to a small fraction of one.
    EXPECT_GT(r.before.rms_px, 0.5);
    EXPECT_LT(r.after.median_px, 0.15);
    EXPECT_GT(r.tracks, 200);
    EXPECT_EQ(r.pairs.size(), 6u);
    EXPECT_GT(r.tracks_by_views.rbegin()->first, 2);  // tracks across more than two images
  }
}

TEST(BundleAdjust, TheSameResultWithOneThreadOrTwo) {
  const BiasedAoi& aoi = biased_aoi();
  BundleAdjustOptions o = options_for(aoi.config);
  o.threads = 1;
  const BundleAdjustResult one = bundle_adjust(aoi.images, o);
  o.threads = 2;
  const BundleAdjustResult two = bundle_adjust(aoi.images, o);
  for (std::size_t i = 0; i < one.images.size(); ++i) {
    EXPECT_EQ(one.images[i].dx, two.images[i].dx);
    EXPECT_EQ(one.images[i].dy, two.images[i].dy);
  }
  EXPECT_EQ(one.tracks, two.tracks);
}

TEST(BundleAdjust, FilesReadBackAsTheCorrectedRpcs) {
  const BiasedAoi& aoi = biased_aoi();
  const BundleAdjustOptions o = options_for(aoi.config);
  const BundleAdjustResult r = bundle_adjust(aoi.images, o);
  testing::TempDir dir("bundle-adjust-files");
  write_adjustment(dir.path(), aoi.images, o, r);
  const auto rpcs = read_adjusted_rpcs(dir.path() / "rpcs.json");
  ASSERT_EQ(rpcs.size(), aoi.images.size());
  for (std::size_t i = 0; i < aoi.images.size(); ++i) {
    const geometry::RpcModel& c = rpcs.at(aoi.images[i].id);
    const auto& rpc = aoi.images[i].rpc;
    const Eigen::Vector2d d = c.project(rpc.lon_off, rpc.lat_off, rpc.height_off) -
                              rpc.project(rpc.lon_off, rpc.lat_off, rpc.height_off);
    EXPECT_NEAR(d.x(), r.images[i].dx, 1e-9);
    EXPECT_NEAR(d.y(), r.images[i].dy, 1e-9);
    EXPECT_TRUE(fs::exists(dir.path() / (aoi.images[i].id + ".RPB")));
  }
  const auto j = nlohmann::json::parse(std::ifstream(dir.path() / "adjust.json"));
  EXPECT_EQ(j["images"].size(), aoi.images.size());
  EXPECT_EQ(j["options"]["gauge"], "reference");
}

TEST(BundleAdjust, RefusesBadInputByName) {
  const BiasedAoi& aoi = biased_aoi();
  BundleAdjustOptions o = options_for(aoi.config);
  auto message = [&](const std::vector<AdjustImage>& images, const BundleAdjustOptions& opts) {
    try {
      bundle_adjust(images, opts);
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message({aoi.images[0]}, o).find("at least 2 images"), std::string::npos);
  BundleAdjustOptions flat = o;
  flat.height_max = flat.height_min;
  EXPECT_NE(message(aoi.images, flat).find("height range"), std::string::npos);
  BundleAdjustOptions ref = o;
  ref.reference = 9;
  EXPECT_NE(message(aoi.images, ref).find("reference = 9"), std::string::npos);
  // An image that overlaps none of the others: the Pleiades crop, far away.
  std::vector<AdjustImage> images = aoi.images;
  images.push_back({"reunion", testing::pleiades(1), geometry::read_rpc(testing::pleiades(1))});
  const std::string m = message(images, o);
  EXPECT_NE(m.find("img_01.tif"), std::string::npos) << m;
  EXPECT_NE(m.find("'reunion'"), std::string::npos) << m;
}

TEST(BundleAdjust, RealPleiadesPairRowErrorBelowAFifthOfAPixel) {
  const fs::path img1 = testing::pleiades(1), img2 = testing::pleiades(2);
  const std::vector<AdjustImage> images{{"img_01", img1, geometry::read_rpc(img1)}, {"img_02", img2, geometry::read_rpc(img2)}};
  BundleAdjustOptions o;
  o.height_min = 2100;
  o.height_max = 2500;
  o.keypoints.window = 512;
  o.threads = 2;
  const BundleAdjustResult r = bundle_adjust(images, o);
  std::cout << r.brief() << "\n";
  EXPECT_GT(r.tracks, 300);
  auto row_error = [&](const geometry::RpcModel& rpc1, const geometry::RpcModel& rpc2, const std::string& name) {
    auto p1 = raster::GdalSource::open(img1);
    auto p2 = raster::GdalSource::open(img2);
    RectifyOptions ro;
    ro.tile = 256;
    ro.overlap = 32;
    ro.height_min = o.height_min;
    ro.height_max = o.height_max;
    ro.stream.threads = 2;
    testing::TempDir dir(name);
    const RectifySummary s = rectify_pair({p1.get(), rpc1, "img_01.tif"}, {p2.get(), rpc2, "img_02.tif"}, ro, dir.path());
    std::cout << name << ": RPC-based row error mean " << s.evaluation.mean_dy << " px, median " << s.evaluation.median_dy
              << " px\n";
    return s.evaluation.mean_dy;
  };
  const double before = row_error(images[0].rpc, images[1].rpc, "pleiades-shipped");
  const double after = row_error(r.corrected(0, images[0].rpc), r.corrected(1, images[1].rpc), "pleiades-adjusted");
  EXPECT_GT(before, 0.4);
  EXPECT_LT(after, 0.2);
}

}  // namespace
}  // namespace tessera::stereo
