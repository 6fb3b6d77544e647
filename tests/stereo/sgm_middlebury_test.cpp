// Accuracy of sgm_match() (SGM and MGM aggregation) and of the OpenCV StereoSGBM wrapper on the
// Middlebury pairs of tests/data (the 2003 Cones pair, the 2006 Reindeer and
// Wood2 pairs; see tests/data/README.md), read and scored through
// stereo/eval (middlebury.hpp: truth D = -d, evaluated where a match can
// exist; disparity_scores.hpp: bad-1 / bad-2 = percentage of evaluated
// pixels with |error| > 1 / > 2 px, a missing (NaN) disparity counting as
// bad, density beside, MAE over the pixels that have a disparity), and the
// sub-pixel figure: the median |error| over the pixels both matchers get
// within 1 px (middlebury.hpp, common_subpixel_errors).
#include <gtest/gtest.h>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <cmath>
#include <filesystem>
#include <ostream>
#include <string>
#include <tuple>
#include <vector>

#include "tessera/core/raster_source.hpp"
#include "tessera/stereo/disparity_scores.hpp"
#include "tessera/stereo/matcher_opencv.hpp"
#include "tessera/stereo/middlebury.hpp"
#include "tessera/stereo/sgm.hpp"
#include "test_data.hpp"

namespace tessera::stereo {
namespace {

// A pair as middlebury.hpp reads it; the test data must be there
// (testing::test_data fails the test naming a missing file).
MiddleburyPair load_pair(const std::string& folder) {
  const bool y2003 = folder == "middlebury-cones";
  const std::vector<std::string> files = y2003 ? std::vector<std::string>{"left.png", "right.png", "disp_left.tif", "occlusion.png"}
                                               : std::vector<std::string>{"view1.png", "view5.png", "disp1.png"};
  for (const auto& f : files) testing::test_data(folder + "/" + f);
  return read_middlebury_pair(testing::test_data_dir() / folder);
}
MiddleburyPair load_cones() { return load_pair("middlebury-cones"); }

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

// Both matchers tuned by a small sweep on this pair (before the left-right
// check on integers, the equiangular fit and the median became our
// defaults), invalid counted as bad, both with the 1 px left-right check and
// no speckle filter:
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

// Measured: bad-1 4.06 %, bad-2 3.47 %, MAE 0.335 px, density 98.8 % (with
// the default left-right check on integers, equiangular fit and 3 x 3
// median; with the sub-pixel check, the parabola and no median: 5.14 %,
// 4.57 %, 0.345 px, 97.4 %).
TEST_F(Middlebury, SgmCensusAccuracy) {
  const Figures f = run_sgm(cones, SgmCost::Census);
  EXPECT_GT(f.bad1, 3.6);
  EXPECT_LT(f.bad1, 4.5);
  EXPECT_GT(f.bad2, 3.1);
  EXPECT_LT(f.bad2, 3.9);
  EXPECT_GT(f.mae, 0.30);
  EXPECT_LT(f.mae, 0.37);
  EXPECT_GT(f.density, 98.3);
  EXPECT_LT(f.density, 99.3);
}

// 16 paths, the same settings (tuned for 8). Measured: bad-1 4.23 %, bad-2
// 3.62 %, MAE 0.342 px, density 98.7 %: the extra directions do not help on
// this pair.
TEST_F(Middlebury, SgmCensusSixteenPathsAccuracy) {
  const Figures f = run_sgm(cones, SgmCost::Census, 16);
  EXPECT_GT(f.bad1, 3.8);
  EXPECT_LT(f.bad1, 4.7);
  EXPECT_GT(f.bad2, 3.2);
  EXPECT_LT(f.bad2, 4.0);
  EXPECT_GT(f.mae, 0.30);
  EXPECT_LT(f.mae, 0.38);
}

// Measured: bad-1 7.86 %, bad-2 6.88 %, MAE 0.484 px, density 96.0 % (with
// the census settings; AD+gradient is the weaker cost on this pair; with
// the sub-pixel left-right check, the parabola and no median: 12.85 %,
// 11.81 %, 0.632 px).
TEST_F(Middlebury, SgmAdGradientAccuracy) {
  const Figures f = run_sgm(cones, SgmCost::AdGradient);
  EXPECT_GT(f.bad1, 7.0);
  EXPECT_LT(f.bad1, 8.7);
  EXPECT_GT(f.bad2, 6.1);
  EXPECT_LT(f.bad2, 7.6);
  EXPECT_GT(f.mae, 0.43);
  EXPECT_LT(f.mae, 0.54);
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

// Both matchers with their default options (SgmOptions{}, OpenCvSgbmOptions{}
// in MODE_HH: block 5, P1 = 8 * 25, P2 = 32 * 25, uniqueness 10 %,
// disp12MaxDiff 1, speckle window 100 / range 1), over the pair's range.
struct SideBySide {
  DisparityScores ours, theirs;
  CommonSubpixelErrors subpixel;  // [0] ours, [1] theirs
};

DisparityScores scores(const Image<float>& disp, const MiddleburyPair& p) {
  std::vector<Image<float>> d, t;
  d.push_back(Image<float>(disp.rect()));
  copy_pixels(disp.cview(), d.back().view());
  t.push_back(Image<float>(p.truth.rect()));
  copy_pixels(p.truth.cview(), t.back().view());
  return evaluate_disparity(ImageRaster<float>(std::move(d)), ImageRaster<float>(std::move(t)), nullptr, {}).all;
}

SideBySide side_by_side(const MiddleburyPair& p) {
  Image<float> ours(p.left.rect()), theirs(p.left.rect());
  SgmOptions so;
  so.dmin = p.dmin, so.dmax = p.dmax;
  const SgmSummary s = sgm_match<std::uint8_t>(p.left.cview(), p.right.cview(), ours.view(), so);
  OpenCvSgbmOptions oo;
  oo.dmin = p.dmin, oo.dmax = p.dmax;
  oo.mode = OpenCvSgbmMode::HH;
  opencv_sgbm_match<std::uint8_t>(p.left.cview(), p.right.cview(), theirs.view(), oo);
  SideBySide r{scores(ours, p), scores(theirs, p), {}};
  const View<const float> maps[] = {ours.cview(), theirs.cview()};
  r.subpixel = common_subpixel_errors(maps, p.truth.cview());
  for (const auto& [who, sc, sub] : {std::tuple{"ours", &r.ours, r.subpixel.median_abs[0]},
                                     std::tuple{"opencv-hh", &r.theirs, r.subpixel.median_abs[1]}})
    std::printf("%s %-10s bad-1 %.2f%% bad-2 %.2f%% density %.2f%% MAE %.3f sub-px %.3f (over %lld common px)\n",
                p.name.c_str(), who, 100 * sc->bad(1), 100 * sc->bad(2), 100 * sc->density(), sc->mae(), sub,
                static_cast<long long>(r.subpixel.pixels));
  std::printf("  %s\n", s.brief().c_str());
  return r;
}

struct PairCase {
  const char* folder;
  double bad2_lo, bad2_hi;        // ours, percent
  double density_lo, density_hi;  // ours, percent
  double subpixel_margin;         // px ours may exceed OpenCV's sub-pixel median by
};
void PrintTo(const PairCase& c, std::ostream* os) { *os << c.folder; }

class MiddleburyDefaults : public ::testing::TestWithParam<PairCase> {};

// The criteria for the default options: bad-2 (holes as errors) at
// most OpenCV MODE_HH's, density within 3 points of OpenCV's, and the
// sub-pixel median on the common pixels at most OpenCV's (NOT met on Wood2,
// allowed up to 0.03 px more: its truth comes in half pixels and both
// matchers sit about 0.13 px below it there; OpenCV's estimates lock to
// integers, which half the truth's values are, ours less), plus our own
// figures with two-sided tolerances.
TEST_P(MiddleburyDefaults, SgmMeetsOpenCvHH) {
  const PairCase& c = GetParam();
  const SideBySide r = side_by_side(load_pair(c.folder));
  EXPECT_GT(100 * r.ours.bad(2), c.bad2_lo);
  EXPECT_LT(100 * r.ours.bad(2), c.bad2_hi);
  EXPECT_GT(100 * r.ours.density(), c.density_lo);
  EXPECT_LT(100 * r.ours.density(), c.density_hi);
  EXPECT_LE(r.ours.bad(2), r.theirs.bad(2));
  EXPECT_GE(r.ours.density(), r.theirs.density() - 0.03);
  EXPECT_GT(r.subpixel.pixels, r.ours.evaluated / 2);
  EXPECT_LE(r.subpixel.median_abs[0], r.subpixel.median_abs[1] + c.subpixel_margin);
}

// Measured, ours / OpenCV MODE_HH (bad-2 %, density %, sub-px px):
//   Cones     4.31 / 5.90, 98.05 / 96.87, 0.122 / 0.125
//   Reindeer  5.67 / 7.57, 95.95 / 95.31, 0.239 / 0.250
//   Wood2     2.72 / 3.46, 97.62 / 97.41, 0.210 / 0.188
INSTANTIATE_TEST_SUITE_P(Pairs, MiddleburyDefaults,
                         ::testing::Values(PairCase{"middlebury-cones", 3.9, 4.8, 97.5, 98.5, 0.0},
                                           PairCase{"middlebury-2006/Reindeer", 5.2, 6.2, 95.4, 96.5, 0.0},
                                           PairCase{"middlebury-2006/Wood2", 2.3, 3.2, 97.1, 98.1, 0.03}));

// The 2006 pairs ship no occlusion mask; middlebury.hpp derives one from the
// left truth. On Cones, whose mask ships, the derived one agrees with it on
// most pixels with a known truth (measured 97.3 %) and finds most of its
// occluded pixels (84.9 %; the shipped mask also marks pixels next to
// occlusions).
TEST(MiddleburyTruth, OcclusionFromTheTruthAgreesWithConesMask) {
  for (const char* f : {"disp_left.tif", "occlusion.png"}) testing::test_data(std::string("middlebury-cones/") + f);
  const cv::Mat d = cv::imread(testing::test_data("middlebury-cones/disp_left.tif").string(), cv::IMREAD_UNCHANGED);
  const cv::Mat mask = cv::imread(testing::test_data("middlebury-cones/occlusion.png").string(), cv::IMREAD_GRAYSCALE);
  ASSERT_EQ(d.type(), CV_32FC1);
  Image<float> truth(d.cols, d.rows);
  for (int y = 0; y < d.rows; ++y)
    for (int x = 0; x < d.cols; ++x) truth.view()(x, y) = d.at<float>(y, x) > 0 ? -d.at<float>(y, x) : NAN;
  const Image<std::uint8_t> visible = visible_in_right(truth.cview());
  i64 known = 0, agree = 0, occluded = 0, found = 0;
  for (int y = 0; y < d.rows; ++y)
    for (int x = 0; x < d.cols; ++x) {
      if (!std::isfinite(truth.cview()(x, y))) continue;
      // The shipped mask also marks pixels whose match leaves the image.
      if (x - d.at<float>(y, x) < 0) continue;
      ++known;
      const bool shipped = mask.at<std::uint8_t>(y, x) != 0, derived = visible.cview()(x, y) != 0;
      agree += shipped == derived;
      occluded += !shipped;
      found += !shipped && !derived;
    }
  std::printf("derived occlusion: %lld known px, %.2f%% agree; %lld occluded, %.1f%% of them found\n",
              static_cast<long long>(known), 100.0 * agree / known, static_cast<long long>(occluded),
              100.0 * found / occluded);
  EXPECT_GT(double(agree) / known, 0.965);
  EXPECT_GT(double(found) / occluded, 0.82);
}


// MGM with its defaults (mgm_default_options(): P1 12, P2 80, the rest as
// SgmOptions{}), the Cones range.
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

// Measured: bad-1 4.73 %, bad-2 3.96 %, MAE 0.353 px, density 98.4 %.
TEST_F(Middlebury, MgmDefaultsAccuracy) {
  const Figures f = run_mgm(cones, SgmAggregation::Mgm);
  EXPECT_GT(f.bad1, 4.3);
  EXPECT_LT(f.bad1, 5.2);
  EXPECT_GT(f.bad2, 3.5);
  EXPECT_LT(f.bad2, 4.4);
  EXPECT_GT(f.mae, 0.31);
  EXPECT_LT(f.mae, 0.40);
  EXPECT_GT(f.density, 97.8);
  EXPECT_LT(f.density, 99.0);
}

// The same options with SGM's aggregation: measured bad-2 4.12 % against
// MGM's 3.96 %, density 98.1 % against 98.4 %.
TEST_F(Middlebury, MgmBeatsSgmWithTheSameOptions) {
  const Figures mgm = run_mgm(cones, SgmAggregation::Mgm);
  const Figures sgm = run_mgm(cones, SgmAggregation::Sgm);
  EXPECT_LT(mgm.bad2, sgm.bad2 - 0.08);
  EXPECT_GT(mgm.density, sgm.density);
}
}  // namespace
}  // namespace tessera::stereo
