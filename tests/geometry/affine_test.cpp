// Tests of affine cameras and affine epipolar geometry (affine.hpp): synthetic
// affine pairs rectified to shared rows (1e-6 px), the Taylor expansion of the
// real Pleiades RPCs, RANSAC on matches with outliers, the vertical
// refinement and the robust disparity range.
#include "tessera/geometry/affine.hpp"

#include <Eigen/Dense>
#include <gtest/gtest.h>

#include <cstdio>
#include <random>

#include "tessera/core/error.hpp"
#include "test_data.hpp"

namespace tessera::geometry {
namespace {

AffineCamera random_affine_camera(std::mt19937& rng, double tilt) {
  std::uniform_real_distribution<double> u(-1, 1);
  AffineCamera c;
  // About 2 px per metre, a rotation of the image axes and a tilt that makes
  // heights move points along a (mostly horizontal) direction.
  const double angle = 0.3 * u(rng), gsd = 2.0 + 0.2 * u(rng);
  c.P(0, 0) = gsd * std::cos(angle), c.P(0, 1) = gsd * std::sin(angle), c.P(0, 2) = tilt + 0.1 * u(rng);
  c.P(1, 0) = gsd * std::sin(angle), c.P(1, 1) = -gsd * std::cos(angle), c.P(1, 2) = 0.2 * u(rng);
  c.P(0, 3) = 500 + 100 * u(rng), c.P(1, 3) = 500 + 100 * u(rng);
  c.P(2, 3) = 1;
  return c;
}

TEST(Affine, SyntheticPairSharesRowsAfterRectification) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int trial = 0; trial < 20; ++trial) {
    const AffineCamera c1 = random_affine_camera(rng, -0.6), c2 = random_affine_camera(rng, 0.7);
    const Eigen::Matrix3d F = affine_fundamental_matrix(c1, c2);
    EXPECT_NEAR(F.norm(), 1.0, 1e-12);
    const RectifyingSimilarities S = rectifying_similarities(F);
    // S1 is a rotation, S2 a similarity (no shear, no mirror).
    const Eigen::Matrix2d R1 = S.S1.topLeftCorner<2, 2>(), R2 = S.S2.topLeftCorner<2, 2>();
    EXPECT_LT((R1 * R1.transpose() - Eigen::Matrix2d::Identity()).norm(), 1e-12);
    EXPECT_GT(R1.determinant(), 0);
    EXPECT_GT(R2.determinant(), 0);
    EXPECT_NEAR(R2(0, 0), R2(1, 1), 1e-12);
    EXPECT_NEAR(R2(0, 1), -R2(1, 0), 1e-12);
    double worst = 0, worst_epipolar = 0;
    for (int k = 0; k < 200; ++k) {
      const Eigen::Vector3d X(300 * u(rng), 300 * u(rng), 100 * u(rng));
      const Eigen::Vector2d x1 = c1.project_enu(X), x2 = c2.project_enu(X);
      worst_epipolar = std::max(worst_epipolar, std::abs(Eigen::Vector3d(x2.x(), x2.y(), 1).dot(F * Eigen::Vector3d(x1.x(), x1.y(), 1))));
      const Eigen::Vector2d r1 = apply_homography(S.S1, x1), r2 = apply_homography(S.S2, x2);
      worst = std::max(worst, std::abs(r1.y() - r2.y()));
    }
    EXPECT_LT(worst_epipolar, 1e-9);
    EXPECT_LT(worst, 1e-6) << "trial " << trial;
  }
}

TEST(Affine, RejectsDegenerateInput) {
  std::mt19937 rng(3);
  const AffineCamera c = random_affine_camera(rng, 0.5);
  // The same camera twice: no baseline, F vanishes.
  EXPECT_THROW(affine_fundamental_matrix(c, c), InputError);
  Eigen::Matrix3d F = Eigen::Matrix3d::Identity();
  EXPECT_THROW(rectifying_similarities(F), InputError);
  EXPECT_THROW(estimate_affine_fundamental(std::vector<Match>(3)), InputError);
  EXPECT_THROW(disparity_range(std::vector<Match>{}), InputError);
}

// The first-order expansion of a real RPC reproduces it at the point and stays
// close nearby; two of them give an F whose rectification aligns the RPC rows.
TEST(Affine, RealPairTaylorExpansionAndRectification) {
  const RpcModel r1 = read_rpc(testing::pleiades(1)), r2 = read_rpc(testing::pleiades(2));
  const Localization centre = localize(r1, 512, 512, 2300);
  ASSERT_TRUE(centre.ok());
  const LocalFrame frame(centre.lon, centre.lat, 2300);
  const AffineCamera a1 = affine_approximation(r1, centre.lon, centre.lat, 2300, frame);
  const AffineCamera a2 = affine_approximation(r2, centre.lon, centre.lat, 2300, frame);
  EXPECT_LT((a1.project(centre.lon, centre.lat, 2300) - Eigen::Vector2d(512, 512)).norm(), 1e-9);
  // Approximation error over a 200 px tile and over the whole image.
  const AffineApproximationError tile = affine_approximation_error(r1, a1, Rect{412, 412, 200, 200}, 2200, 2400);
  const AffineApproximationError whole = affine_approximation_error(r1, a1, Rect{0, 0, 1024, 1024}, 2200, 2400);
  std::printf("affine approximation of img_01 at its centre: 200 px tile max %.3g px (mean %.3g), "
              "whole image max %.3g px (mean %.3g)\n", tile.max_px, tile.mean_px, whole.max_px, whole.mean_px);
  EXPECT_EQ(tile.samples, 3 * 121);
  // Measured: 0.0177 px on the tile, 0.0987 px over the whole image.
  EXPECT_GT(tile.max_px, 0.008);
  EXPECT_LT(tile.max_px, 0.035);
  EXPECT_GT(whole.max_px, 0.05);  // the error grows away from the point
  EXPECT_LT(whole.max_px, 0.2);

  const Eigen::Matrix3d F = affine_fundamental_matrix(a1, a2);
  const RectifyingSimilarities S = rectifying_similarities(F);
  // RPC correspondences in the tile around the expansion point.
  std::vector<Match> matches;
  for (double h = 2200; h <= 2400; h += 50)
    for (int j = 0; j <= 10; ++j)
      for (int i = 0; i <= 10; ++i) {
        const Localization l = localize(r1, 412 + 20 * i, 412 + 20 * j, h);
        ASSERT_TRUE(l.ok());
        const Eigen::Vector2d x1(412 + 20 * i, 412 + 20 * j), x2 = r2.project(l.lon, l.lat, h);
        matches.push_back({apply_homography(S.S1, x1), apply_homography(S.S2, x2)});
      }
  double worst = 0;
  for (const Match& m : matches) worst = std::max(worst, std::abs(m.p1.y() - m.p2.y()));
  const VerticalAlignmentSummary v = refine_vertical_alignment(matches);
  std::printf("real pair rectified by the affine F: max row error %.3g px in a 200 px tile; "
              "shear/translation refinement rms %.3g -> %.3g px\n", worst, v.rms_before_px, v.rms_after_px);
  // Measured: 0.00169 px.
  EXPECT_GT(worst, 0.0005);
  EXPECT_LT(worst, 0.005);
  EXPECT_LE(v.rms_after_px, v.rms_before_px);
  const DisparityRangeSummary d = disparity_range(matches);
  EXPECT_EQ(d.outliers, 0);
  EXPECT_LT(d.min, d.max);
}

TEST(Affine, RansacFindsTheEpipolarModelDespiteOutliers) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1, 1);
  std::normal_distribution<double> noise(0, 0.2);
  const AffineCamera c1 = random_affine_camera(rng, -0.5), c2 = random_affine_camera(rng, 0.6);
  std::vector<Match> matches;
  for (int k = 0; k < 300; ++k) {
    const Eigen::Vector3d X(300 * u(rng), 300 * u(rng), 100 * u(rng));
    Eigen::Vector2d x1 = c1.project_enu(X), x2 = c2.project_enu(X);
    x1 += Eigen::Vector2d(noise(rng), noise(rng));
    x2 += Eigen::Vector2d(noise(rng), noise(rng));
    if (k % 5 == 0) x2 += Eigen::Vector2d(40 * u(rng), 40 + 30 * u(rng));  // 20 % outliers
    matches.push_back({x1, x2});
  }
  const AffineFundamentalSummary s = estimate_affine_fundamental(matches);
  const AffineFundamentalSummary again = estimate_affine_fundamental(matches);
  EXPECT_EQ(s.F, again.F);  // deterministic
  int true_outliers_kept = 0;
  for (int k = 0; k < 300; k += 5) true_outliers_kept += s.inliers[static_cast<std::size_t>(k)];
  EXPECT_LE(true_outliers_kept, 2);
  EXPECT_GE(s.inlier_count, 230);
  EXPECT_LE(s.inlier_count, 242);
  EXPECT_LT(s.rms_epipolar_px, 0.4);
  // It agrees with the true F (up to sign).
  Eigen::Matrix3d truth = affine_fundamental_matrix(c1, c2);
  if (truth.cwiseProduct(s.F).sum() < 0) truth = -truth;
  EXPECT_LT((truth - s.F).norm(), 0.02);
}

TEST(Affine, VerticalRefinementRecoversShearAndIgnoresOutliers) {
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> u(0, 1000);
  std::normal_distribution<double> noise(0, 0.05);
  std::vector<Match> m;
  for (int k = 0; k < 100; ++k) {
    const double x = u(rng), y = u(rng);
    // Secondary rows are off by -(0.002 x + 1.5).
    m.push_back({{x, y}, {x + 10, y - 0.002 * x - 1.5 + noise(rng)}});
  }
  m[7].p2.y() += 25;  // one wild match
  const VerticalAlignmentSummary s = refine_vertical_alignment(m);
  EXPECT_NEAR(s.shear, 0.002, 5e-5);
  EXPECT_NEAR(s.translation, 1.5 - 0.002 * 10, 0.03);
  EXPECT_EQ(s.inliers, 99);
  EXPECT_LT(s.rms_after_px, 0.08);
  EXPECT_GT(s.rms_before_px, 0.5);
  const Eigen::Vector2d fixed = apply_homography(vertical_correction(s), m[3].p2);
  EXPECT_NEAR(fixed.y(), m[3].p1.y(), 0.2);
}

// Matches in a narrow band of columns fix the rows there, not a shear over
// a whole tile: with the tile's width given, the translation is fitted alone.
TEST(Affine, MatchesInANarrowBandGiveTheTranslationAlone) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> noise(0, 0.2);
  std::vector<Match> narrow, wide;
  for (int k = 0; k < 25; ++k) {
    const double y = 600 * u(rng);
    const double xn = 370 + 20 * u(rng), xw = 600 * u(rng);
    // Rows off by a constant 1.5 px (an RPC bias), no shear.
    narrow.push_back({{xn, y}, {xn + 10, y - 1.5 + noise(rng)}});
    wide.push_back({{xw, y}, {xw + 10, y - 1.5 + noise(rng)}});
  }
  VerticalAlignmentOptions o;
  o.span_px = 600;
  const VerticalAlignmentSummary free_fit = refine_vertical_alignment(narrow);
  const VerticalAlignmentSummary n = refine_vertical_alignment(narrow, o);
  EXPECT_FALSE(free_fit.shear_dropped);
  EXPECT_TRUE(n.shear_dropped);
  EXPECT_EQ(n.shear, 0);
  EXPECT_NEAR(n.translation, 1.5, 0.15);
  // Over the tile the free fit's correction strays from the constant 1.5 px
  // more than the translation alone does.
  const auto row_error = [](const VerticalAlignmentSummary& v, double x) { return std::abs(v.shear * x + v.translation - 1.5); };
  EXPECT_LT(std::max(row_error(n, 0), row_error(n, 600)), 0.15);
  const VerticalAlignmentSummary w = refine_vertical_alignment(wide, o);
  EXPECT_FALSE(w.shear_dropped);  // spread matches keep their (small) shear
  EXPECT_LT(std::max(row_error(w, 0), row_error(w, 600)), 0.3);
  o.span_px = -1;
  EXPECT_THROW(refine_vertical_alignment(narrow, o), InputError);
}

TEST(Affine, OneOutlierDoesNotBlowUpTheDisparityRange) {
  std::vector<Match> m;
  for (int k = 0; k < 50; ++k) m.push_back({{100.0 + k, 50}, {100.0 + k - 20 + 0.2 * (k % 11), 50}});
  DisparityRangeOptions o;
  o.margin_px = 2;
  o.margin_fraction = 0;
  const DisparityRangeSummary clean = disparity_range(m, o);
  EXPECT_NEAR(clean.min, -22, 1e-9);
  EXPECT_NEAR(clean.max, -16, 1e-9);
  m.push_back({{300, 50}, {900, 50}});  // D = 600
  const DisparityRangeSummary with_outlier = disparity_range(m, o);
  EXPECT_EQ(with_outlier.outliers, 1);
  EXPECT_NEAR(with_outlier.min, clean.min, 1e-9);
  EXPECT_NEAR(with_outlier.max, clean.max, 1e-9);
  o.margin_px = -1;
  EXPECT_THROW(disparity_range(m, o), InputError);
}

}  // namespace
}  // namespace tessera::geometry
