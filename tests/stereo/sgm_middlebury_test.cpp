// Accuracy of sgm_match() (SGM and MGM aggregation) and of the OpenCV StereoSGBM wrapper on the
// Middlebury 2003 Cones pair (tests/data/middlebury-cones; see
// tests/data/README.md). Middlebury's disparity d >= 0 means x_right = x_left - d, so the
// ground truth in this project's convention is D = -d. Figures: over the
// non-occluded pixels with known truth, bad-1 / bad-2 = percentage with
// |error| > 1 / > 2 px, a missing (NaN) disparity counting as bad, and the
// mean absolute error over the pixels that have a disparity.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <string>

#include "tessera/core/raster_source.hpp"
#include "tessera/stereo/disparity_scores.hpp"
#include "tessera/stereo/matcher_opencv.hpp"
#include "tessera/stereo/middlebury.hpp"
#include "tessera/stereo/sgm.hpp"
#include "test_data.hpp"

namespace tessera::stereo {
namespace {

// The pair as middlebury.hpp reads it; the test data must be there
// (testing::test_data fails the test naming a missing file).
MiddleburyPair load_cones() {
  for (const char* f : {"left.png", "right.png", "disp_left.tif", "occlusion.png"})
    testing::test_data(std::string("middlebury-cones/") + f);
  return read_middlebury_pair(testing::test_data_dir() / "middlebury-cones");
}

struct Figures {  // percentages, pixels
  double bad1 = 0, bad2 = 0, mae = 0, density = 0;
};

// The scores of disparity_scores.hpp on the pixels middlebury.hpp evaluates.
Figures evaluate(Image<float> disp, const MiddleburyPair& c) {
  std::vector<Image<float>> d, t;
  d.push_back(std::move(disp));
  t.push_back(Image<float>(c.truth.rect()));
  copy_pixels(c.truth.cview(), t.back().view());
  const DisparityScores s =
      evaluate_disparity(ImageRaster<float>(std::move(d)), ImageRaster<float>(std::move(t)), nullptr, {}).all;
  return Figures{100.0 * s.bad(1), 100.0 * s.bad(2), s.mae(), 100.0 * s.density()};
}

class Middlebury : public ::testing::Test {
 protected:
  void SetUp() override { cones = load_cones(); }
  MiddleburyPair cones;
};

// Both matchers tuned by a small sweep on this pair, invalid counted as bad,
// both with the 1 px left-right check and no speckle filter:
//  ours: census 5x5 / 7x5, P1 8..18, P2 30..160, g 0/32/64, uniqueness 0/0.05;
//  OpenCV MODE_HH: block 3/5/7, P1 = 4..32 bs^2, P2 = 4 P1, uniqueness 0/5/10.
SgmOptions cones_sgm_options(SgmCost cost) {
  SgmOptions o;
  o.dmin = -64;  // cones: d in [0, 60)
  o.dmax = 0;
  o.cost = cost;
  o.census_width = 5;
  o.census_height = 5;
  o.p1 = 10;
  o.p2 = 30;
  o.p2_gradient_scale = 64;
  o.uniqueness_ratio = 0;
  o.speckle_max_size = 0;
  return o;
}

OpenCvSgbmOptions cones_opencv_options(OpenCvSgbmMode mode) {
  OpenCvSgbmOptions o;
  o.dmin = -64;
  o.dmax = 0;
  o.mode = mode;
  o.block_size = 3;
  o.p1 = 16 * 9;
  o.p2 = 64 * 9;
  o.uniqueness_ratio = 0;
  o.speckle_window = 0;
  o.lr_max_diff = 1;
  return o;
}

Figures run_sgm(const MiddleburyPair& c, SgmCost cost, int paths = 8) {
  Image<float> disp(c.left.width(), c.left.height());
  SgmOptions o = cones_sgm_options(cost);
  o.paths = paths;
  const SgmSummary s = sgm_match<std::uint8_t>(c.left.cview(), c.right.cview(), disp.view(), o);
  const Figures f = evaluate(std::move(disp), c);
  std::printf("tessera sgm %s %d paths: bad-1 %.2f%% bad-2 %.2f%% MAE %.3f density %.1f%% (%s)\n",
              sgm_cost_name(cost).c_str(), paths, f.bad1, f.bad2, f.mae, f.density, s.brief().c_str());
  return f;
}

Figures run_opencv(const MiddleburyPair& c, OpenCvSgbmMode mode) {
  Image<float> disp(c.left.width(), c.left.height());
  const OpenCvSgbmSummary s =
      opencv_sgbm_match<std::uint8_t>(c.left.cview(), c.right.cview(), disp.view(), cones_opencv_options(mode));
  const Figures f = evaluate(std::move(disp), c);
  std::printf("opencv %s: bad-1 %.2f%% bad-2 %.2f%% MAE %.3f density %.1f%% (%s)\n",
              opencv_sgbm_mode_name(mode).c_str(), f.bad1, f.bad2, f.mae, f.density, s.brief().c_str());
  return f;
}

// Measured: bad-1 5.14 %, bad-2 4.57 %, MAE 0.345 px, density 97.4 %.
TEST_F(Middlebury, SgmCensusAccuracy) {
  const Figures f = run_sgm(cones, SgmCost::Census);
  EXPECT_GT(f.bad1, 4.6);
  EXPECT_LT(f.bad1, 5.7);
  EXPECT_GT(f.bad2, 4.1);
  EXPECT_LT(f.bad2, 5.1);
  EXPECT_GT(f.mae, 0.30);
  EXPECT_LT(f.mae, 0.40);
}

// 16 paths, the same settings (tuned for 8). Measured: bad-1 5.31 %, bad-2
// 4.75 %, MAE 0.351 px, density 97.3 %: the extra directions do not help on
// this pair.
TEST_F(Middlebury, SgmCensusSixteenPathsAccuracy) {
  const Figures f = run_sgm(cones, SgmCost::Census, 16);
  EXPECT_GT(f.bad1, 4.8);
  EXPECT_LT(f.bad1, 5.9);
  EXPECT_GT(f.bad2, 4.25);
  EXPECT_LT(f.bad2, 5.25);
  EXPECT_GT(f.mae, 0.30);
  EXPECT_LT(f.mae, 0.40);
}

// Measured: bad-1 12.85 %, bad-2 11.81 %, MAE 0.632 px (with the census
// settings; AD+gradient is the weaker cost on this pair).
TEST_F(Middlebury, SgmAdGradientAccuracy) {
  const Figures f = run_sgm(cones, SgmCost::AdGradient);
  EXPECT_GT(f.bad1, 11.5);
  EXPECT_LT(f.bad1, 14.2);
  EXPECT_GT(f.bad2, 10.6);
  EXPECT_LT(f.bad2, 13.0);
  EXPECT_GT(f.mae, 0.56);
  EXPECT_LT(f.mae, 0.70);
}

// Measured: bad-1 5.77 %, bad-2 4.81 %, MAE 0.472 px.
TEST_F(Middlebury, OpenCvHHAccuracy) {
  const Figures f = run_opencv(cones, OpenCvSgbmMode::HH);
  EXPECT_GT(f.bad1, 5.2);
  EXPECT_LT(f.bad1, 6.4);
  EXPECT_GT(f.bad2, 4.3);
  EXPECT_LT(f.bad2, 5.4);
  EXPECT_GT(f.mae, 0.42);
  EXPECT_LT(f.mae, 0.53);
}

TEST_F(Middlebury, SgmNotWorseThanOpenCvHHOnBad2) {
  const Figures ours = run_sgm(cones, SgmCost::Census);
  const Figures theirs = run_opencv(cones, OpenCvSgbmMode::HH);
  EXPECT_LE(ours.bad2, theirs.bad2);
}


// MGM with its defaults (mgm_default_options(): census 9x7, P1 18, P2 120,
// uniqueness 0.05, speckles of 100 px removed), the Cones range.
Figures run_mgm(const MiddleburyPair& c, SgmAggregation aggregation) {
  Image<float> disp(c.left.width(), c.left.height());
  SgmOptions o = mgm_default_options();
  o.dmin = -64;
  o.dmax = 0;
  o.aggregation = aggregation;
  const SgmSummary s = sgm_match<std::uint8_t>(c.left.cview(), c.right.cview(), disp.view(), o);
  const Figures f = evaluate(std::move(disp), c);
  std::printf("tessera %s, MGM's defaults: bad-1 %.2f%% bad-2 %.2f%% MAE %.3f density %.1f%% (%s)\n",
              sgm_aggregation_name(aggregation).c_str(), f.bad1, f.bad2, f.mae, f.density, s.brief().c_str());
  return f;
}

// Measured: bad-1 5.79 %, bad-2 5.14 %, MAE 0.356 px, density 96.9 %.
TEST_F(Middlebury, MgmDefaultsAccuracy) {
  const Figures f = run_mgm(cones, SgmAggregation::Mgm);
  EXPECT_GT(f.bad1, 5.3);
  EXPECT_LT(f.bad1, 6.3);
  EXPECT_GT(f.bad2, 4.7);
  EXPECT_LT(f.bad2, 5.6);
  EXPECT_GT(f.mae, 0.31);
  EXPECT_LT(f.mae, 0.40);
  EXPECT_GT(f.density, 96.0);
  EXPECT_LT(f.density, 97.8);
}

// The same options with SGM's aggregation: measured bad-2 5.49 % against
// MGM's 5.14 %, density 96.4 % against 96.9 %.
TEST_F(Middlebury, MgmBeatsSgmWithTheSameOptions) {
  const Figures mgm = run_mgm(cones, SgmAggregation::Mgm);
  const Figures sgm = run_mgm(cones, SgmAggregation::Sgm);
  EXPECT_LT(mgm.bad2, sgm.bad2 - 0.15);
  EXPECT_GT(mgm.density, sgm.density);
}
}  // namespace
}  // namespace tessera::stereo
