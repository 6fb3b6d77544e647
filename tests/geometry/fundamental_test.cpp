// Tests of the projective fundamental matrix from matches (fundamental.hpp):
// two synthetic perspective cameras with noise and 20 % outliers (outliers
// rejected, inlier epipolar distances under the threshold, agreement with the
// true F, determinism), points projected through the real Pleiades RPCs (the
// model fits them to 0.01 px, like the affine one), and bad input.
#include "tessera/geometry/fundamental.hpp"

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include <cstdio>
#include <random>

#include "tessera/core/error.hpp"
#include "test_data.hpp"

namespace tessera::geometry {
namespace {

Eigen::Matrix3d cross_matrix(const Eigen::Vector3d& t) {
  Eigen::Matrix3d m;
  m << 0, -t.z(), t.y(), t.z(), 0, -t.x(), -t.y(), t.x(), 0;
  return m;
}

struct PerspectivePair {
  Eigen::Matrix3d K, R;
  Eigen::Vector3d t;
  PerspectivePair() {
    K << 1500, 0, 500, 0, 1500, 500, 0, 0, 1;
    R = (Eigen::AngleAxisd(0.12, Eigen::Vector3d::UnitY()) * Eigen::AngleAxisd(0.03, Eigen::Vector3d::UnitX())).toRotationMatrix();
    t = Eigen::Vector3d(-2.0, 0.1, 0.3);
  }
  Eigen::Vector2d project1(const Eigen::Vector3d& X) const { return (K * X).hnormalized(); }
  Eigen::Vector2d project2(const Eigen::Vector3d& X) const { return (K * (R * X + t)).hnormalized(); }
  // x2 = K (R X + t): F = K^-T [t]x R K^-1.
  Eigen::Matrix3d F() const {
    const Eigen::Matrix3d Ki = K.inverse();
    Eigen::Matrix3d f = Ki.transpose() * cross_matrix(t) * R * Ki;
    return f / f.norm();
  }
};

TEST(Fundamental, PerspectivePairWithOutliers) {
  const PerspectivePair cams;
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1, 1);
  std::normal_distribution<double> noise(0, 0.3);
  std::vector<Match> matches, clean;
  for (int k = 0; k < 300; ++k) {
    // Points at depths 10..20 in front of both cameras, not on a plane.
    const double z = 15 + 5 * u(rng);
    const Eigen::Vector3d X(0.3 * z * u(rng), 0.3 * z * u(rng), z);
    Match m{cams.project1(X), cams.project2(X)};
    clean.push_back(m);
    m.p1 += Eigen::Vector2d(noise(rng), noise(rng));
    m.p2 += Eigen::Vector2d(noise(rng), noise(rng));
    if (k % 5 == 0) {  // 20 % outliers, 20 to 60 px off in a random direction
      const double a = 3.14159265358979 * u(rng), r = 40 + 20 * u(rng);
      m.p2 += r * Eigen::Vector2d(std::cos(a), std::sin(a));
    }
    matches.push_back(m);
  }
  const FundamentalSummary s = estimate_fundamental(matches);
  const FundamentalSummary again = estimate_fundamental(matches);
  EXPECT_EQ(s.F, again.F);  // deterministic
  EXPECT_EQ(s.inliers, again.inliers);
  int outliers_kept = 0;
  for (int k = 0; k < 300; k += 5) outliers_kept += s.inliers[static_cast<std::size_t>(k)];
  std::printf("perspective pair: %lld inliers of 300 (240 true), %d outliers kept, rms %.3f px, max %.3f px\n",
              static_cast<long long>(s.inlier_count), outliers_kept, s.rms_epipolar_px, s.max_epipolar_px);
  // A random 20-60 px jump lands within 1 px of its epipolar line with
  // probability ~1.6 %: about one of the 60 outliers.
  EXPECT_LE(outliers_kept, 3);
  // 0.3 px noise per coordinate loses a few true inliers beyond 1 px.
  EXPECT_GE(s.inlier_count, 225);
  EXPECT_LE(s.inlier_count, 243);
  EXPECT_LE(s.max_epipolar_px, 1.0);
  EXPECT_GT(s.rms_epipolar_px, 0.1);  // the noise is there
  EXPECT_LT(s.rms_epipolar_px, 0.45);
  EXPECT_NEAR(s.F.norm(), 1.0, 1e-12);
  EXPECT_LT(std::abs(s.F.determinant()), 1e-9 * 1e6);  // rank 2 (entries span ~1e-6..1)
  // Against the truth: noise-free points are close to the estimated lines.
  double worst = 0;
  for (const Match& m : clean) worst = std::max(worst, epipolar_distance(s.F, m));
  EXPECT_LT(worst, 1.0);
  Eigen::Matrix3d truth = cams.F();
  double worst_truth = 0;
  for (const Match& m : clean) worst_truth = std::max(worst_truth, epipolar_distance(truth, m));
  EXPECT_LT(worst_truth, 1e-9);
}

TEST(Fundamental, RealRpcPairIsFittedToAHundredthOfAPixel) {
  const RpcModel r1 = read_rpc(testing::pleiades(1)), r2 = read_rpc(testing::pleiades(2));
  std::mt19937 rng(8);
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<Match> matches;
  for (int k = 0; k < 400; ++k) {
    const double x = 1023 * u(rng), y = 1023 * u(rng), h = 2200 + 200 * u(rng);
    const Localization l = localize(r1, x, y, h);
    ASSERT_TRUE(l.ok());
    Match m{{x, y}, r2.project(l.lon, l.lat, h)};
    if (k % 10 == 0) m.p2 += Eigen::Vector2d(0, 30 + 20 * u(rng));  // 10 % outliers across the epipolar lines
    matches.push_back(m);
  }
  const FundamentalSummary p = estimate_fundamental(matches);
  AffineFundamentalOptions ao;
  ao.inlier_threshold_px = 1.0;
  const AffineFundamentalSummary a = estimate_affine_fundamental(matches, ao);
  int outliers_kept = 0;
  for (int k = 0; k < 400; k += 10) outliers_kept += p.inliers[static_cast<std::size_t>(k)];
  std::printf("Pleiades RPC pair, 1024^2 window, 200 m heights: projective F %lld inliers, rms %.4f px; "
              "affine F %lld inliers, rms %.4f px\n",
              static_cast<long long>(p.inlier_count), p.rms_epipolar_px, static_cast<long long>(a.inlier_count),
              a.rms_epipolar_px);
  // Measured: projective 0.0065 px, affine 0.0057 px (the 8-point polish
  // minimises an algebraic error; pushbroom cameras are neither model).
  EXPECT_EQ(outliers_kept, 0);
  EXPECT_EQ(p.inlier_count, 360);
  EXPECT_GT(p.rms_epipolar_px, 1e-4);  // a real model error, not a degenerate fit
  EXPECT_LT(p.rms_epipolar_px, 0.01);
  EXPECT_LT(p.rms_epipolar_px, 1.5 * a.rms_epipolar_px);
}

TEST(Fundamental, RejectsBadInput) {
  std::vector<Match> few(7, Match{{1, 2}, {3, 4}});
  EXPECT_THROW(estimate_fundamental(few), InputError);
  std::vector<Match> nan(10, Match{{1, 2}, {3, 4}});
  nan[3].p1.x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(estimate_fundamental(nan), InputError);
  FundamentalOptions o;
  o.confidence = 1.0;
  EXPECT_THROW(o.validate(), InputError);
  o = {};
  o.inlier_threshold_px = 0;
  EXPECT_THROW(o.validate(), InputError);
  // All points on one line: no F can be fixed by them.
  std::vector<Match> line;
  for (int k = 0; k < 50; ++k) line.push_back({{double(k), 2.0 * k}, {double(k) + 3, 2.0 * k + 1}});
  EXPECT_THROW(estimate_fundamental(line), InputError);
}

}  // namespace
}  // namespace tessera::geometry
