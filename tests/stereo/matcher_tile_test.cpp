// The matchers as streamed tile kernels (matcher.hpp): tiled output against
// a whole-image run (one tile), thread-count independence, the OpenCV
// wrapper as a kernel, and budget errors. Uses the Middlebury Cones pair
// (tests/data/middlebury-cones), which must be present.
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>

#include <cmath>
#include <cstring>
#include <filesystem>

#include "tessera/stereo/matcher.hpp"
#include "test_data.hpp"

namespace tessera::stereo {
namespace {

Image<float> load_grey(const std::string& name) {
  const auto path = testing::test_data("middlebury-cones/" + name);
  const cv::Mat m = cv::imread(path.string(), cv::IMREAD_GRAYSCALE);
  if (m.empty()) return Image<float>();
  Image<float> img(m.cols, m.rows);
  for (int y = 0; y < m.rows; ++y)
    for (int x = 0; x < m.cols; ++x) img(x, y) = m.at<std::uint8_t>(y, x);
  return img;
}

class MatcherTiles : public ::testing::Test {
 protected:
  void SetUp() override {
    Image<float> l = load_grey("left.png"), r = load_grey("right.png");
    ASSERT_FALSE(l.rect().empty() || r.rect().empty())
        << "Middlebury Cones images unreadable under " << testing::test_data_dir() / "middlebury-cones"
        << " (see tests/data/README.md)";
    width = l.width();
    height = l.height();
    std::vector<Image<float>> lb, rb;
    lb.push_back(std::move(l));
    rb.push_back(std::move(r));
    left = std::make_unique<ImageRaster<float>>(std::move(lb));
    right = std::make_unique<ImageRaster<float>>(std::move(rb));
  }

  static MatcherOptions options(MatcherAlgo algo) {
    MatcherOptions o;
    o.algo = algo;
    o.dmin = -64;
    o.dmax = 0;
    o.sgm.census_width = 5;
    o.sgm.census_height = 5;
    o.sgm.p1 = 10;
    o.sgm.p2 = 30;
    o.sgm.p2_gradient_scale = 64;
    o.sgm.uniqueness_ratio = 0;
    o.opencv.block_size = 3;
    return o;
  }

  // Runs the matcher; returns the disparity (and right disparity if asked).
  Image<float> run(const MatcherOptions& o, i64 tile, int threads, MatchSummary* summary = nullptr,
                   Image<float>* right_out = nullptr) {
    ImageRaster<float> disp(width, height, 1, 0.0f), rdisp(width, height, 1, 0.0f);
    StreamOptions so;
    so.tile_width = so.tile_height = tile;
    so.threads = threads;
    so.memory_budget = 1LL << 30;
    const MatchSummary s = match_rasters(*left, *right, disp, right_out ? &rdisp : nullptr, o, so);
    if (summary) *summary = s;
    if (right_out) *right_out = rdisp.band(0).clone();
    return disp.band(0).clone();
  }

  // Pixels where one result has a disparity and the other not, or both
  // have one and they differ by more than 1 px, as a fraction.
  static double fraction_differing(const Image<float>& a, const Image<float>& b) {
    i64 differ = 0;
    for (i64 y = 0; y < a.height(); ++y)
      for (i64 x = 0; x < a.width(); ++x) {
        const float u = a(x, y), v = b(x, y);
        if (std::isnan(u) != std::isnan(v) || (!std::isnan(u) && std::abs(u - v) > 1.0f)) ++differ;
      }
    return double(differ) / double(a.width() * a.height());
  }

  i64 width = 0, height = 0;
  std::unique_ptr<ImageRaster<float>> left, right;
};

TEST_F(MatcherTiles, SgmTiledMatchesWholeImage) {
  const MatcherOptions o = options(MatcherAlgo::Sgm);
  MatchSummary whole_s, tiled_s;
  const Image<float> whole = run(o, 1000, 2, &whole_s);
  const Image<float> tiled = run(o, 128, 2, &tiled_s);
  EXPECT_EQ(whole_s.stream.tiles, 1);
  EXPECT_EQ(tiled_s.stream.tiles, 12);
  const double f = fraction_differing(whole, tiled);
  std::printf("SGM tiled (128, margin %lld) vs whole: %.4f %% of pixels differ by > 1 px; %s\n",
              static_cast<long long>(o.path_margin), 100 * f, tiled_s.brief().c_str());
  EXPECT_LT(f, 0.005);
  EXPECT_GT(double(tiled_s.valid) / double(width * height), 0.8);
  // Without the margin the truncated paths show (so the check above can fail).
  MatcherOptions no_margin = o;
  no_margin.path_margin = 0;
  const double f0 = fraction_differing(whole, run(no_margin, 128, 2));
  std::printf("SGM tiled (128, margin 0) vs whole: %.4f %% of pixels differ by > 1 px\n", 100 * f0);
  EXPECT_GT(f0, 0.005);
}

// MGM (MatcherOptions::mgm, its defaults) as the same kernel: its paths gather 2D cones, whose
// influence fades with distance as SGM's lines do, so the default margin
// holds it too.
TEST_F(MatcherTiles, MgmTiledMatchesWholeImage) {
  MatcherOptions o = options(MatcherAlgo::Mgm);
  MatchSummary whole_s, tiled_s;
  const Image<float> whole = run(o, 1000, 2, &whole_s);
  const Image<float> tiled = run(o, 128, 2, &tiled_s);
  EXPECT_EQ(tiled_s.algo, MatcherAlgo::Mgm);
  EXPECT_EQ(tiled_s.stream.tiles, 12);
  const double f = fraction_differing(whole, tiled);
  std::printf("MGM tiled (128, margin %lld) vs whole: %.4f %% of pixels differ by > 1 px; %s\n",
              static_cast<long long>(o.path_margin), 100 * f, tiled_s.brief().c_str());
  EXPECT_LT(f, 0.005);
  EXPECT_GT(double(tiled_s.valid) / double(width * height), 0.8);
  o.algo = MatcherAlgo::Sgm;  // MatcherOptions::sgm: another result
  const Image<float> sgm = run(o, 1000, 2);
  EXPECT_NE(std::memcmp(whole.data(), sgm.data(), sizeof(float) * width * height), 0);
}

TEST_F(MatcherTiles, SgmRightDisparityTiledMatchesWholeImage) {
  const MatcherOptions o = options(MatcherAlgo::Sgm);
  Image<float> whole_r, tiled_r;
  run(o, 1000, 1, nullptr, &whole_r);
  run(o, 160, 2, nullptr, &tiled_r);
  i64 valid = 0;
  for (i64 i = 0; i < width * height; ++i) valid += !std::isnan(whole_r.data()[i]);
  EXPECT_GT(double(valid) / double(width * height), 0.8);
  EXPECT_LT(fraction_differing(whole_r, tiled_r), 0.005);
}

TEST_F(MatcherTiles, ThreadCountDoesNotChangeTheResult) {
  const MatcherOptions o = options(MatcherAlgo::Sgm);
  const Image<float> one = run(o, 128, 1);
  const Image<float> two = run(o, 128, 2);
  EXPECT_EQ(std::memcmp(one.data(), two.data(), sizeof(float) * width * height), 0);
}

TEST_F(MatcherTiles, OpenCvSgbmAsTileKernel) {
  const MatcherOptions o = options(MatcherAlgo::OpenCvSgbm);
  MatchSummary s;
  const Image<float> whole = run(o, 1000, 1, &s);
  EXPECT_GT(double(s.valid) / double(width * height), 0.8) << s.brief();
  const Image<float> tiled = run(o, 160, 2);
  const double f = fraction_differing(whole, tiled);
  std::printf("OpenCV HH tiled (160) vs whole: %.4f %% differ by > 1 px\n", 100 * f);
  EXPECT_LT(f, 0.02);
}

// The engine fits the job to the budget: a budget too small for tiles of
// 200 with their SGM workspace runs smaller tiles (within the tiling
// tolerance of the whole-image result); below one tile of the smallest side
// the matcher allows, it refuses before any pixel.
TEST_F(MatcherTiles, SmallBudgetsShrinkTheTilesOrFail) {
  MatcherOptions o = options(MatcherAlgo::Sgm);
  const Image<float> whole = run(o, 1000, 1);
  ImageRaster<float> disp(width, height, 1, 0.0f);
  StreamOptions so;
  so.tile_width = so.tile_height = 200;
  so.threads = 1;
  so.memory_budget = 12 << 20;  // a tile of 200 needs ~(200 + 2 * 24)^2 * 64 * 2 bytes of workspace alone
  const MatchSummary s = match_rasters(*left, *right, disp, nullptr, o, so);
  EXPECT_LT(s.stream.tile_width, 200) << s.stream.fit;
  EXPECT_GE(s.stream.tile_width, min_tile_side(o));
  EXPECT_NE(s.stream.fit.find("did not fit"), std::string::npos) << s.stream.fit;
  const double f = fraction_differing(whole, disp.band(0));
  std::printf("SGM tiled (%lld, fitted to 12 MiB) vs whole: %.4f %% differ by > 1 px\n",
              static_cast<long long>(s.stream.tile_width), 100 * f);
  EXPECT_LT(f, 0.005);
  so.memory_budget = 1 << 20;
  EXPECT_THROW(match_rasters(*left, *right, disp, nullptr, o, so), InputError);
}

TEST_F(MatcherTiles, KernelNeedsAGlobalIntensityRange) {
  EXPECT_THROW(matcher_kernel(options(MatcherAlgo::Sgm)), InputError);
  MatcherOptions o = options(MatcherAlgo::Sgm);
  o.sgm.intensity_min = 0;
  o.sgm.intensity_max = 255;
  const MatcherKernel k = matcher_kernel(o);
  EXPECT_EQ(k.spec.halo, o.path_margin);
  EXPECT_EQ(k.spec.min_tile, min_tile_side(o));
}

}  // namespace
}  // namespace tessera::stereo
