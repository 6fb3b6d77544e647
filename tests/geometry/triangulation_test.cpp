// Tests of RPC triangulation (triangulation.hpp): round trips on the real
// Pleiades pair (ground point -> both images -> triangulate -> same point),
// residuals of perturbed matches, and the failure status.
#include "tessera/geometry/triangulation.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "tessera/core/error.hpp"
#include "test_data.hpp"

namespace tessera::geometry {
namespace {

TEST(Triangulation, RoundTripOnTheRealPair) {
  const RpcModel r1 = read_rpc(testing::pleiades(1)), r2 = read_rpc(testing::pleiades(2));
  std::vector<double> x1, y1, x2, y2, lon0, lat0, h0;
  for (double h = 2150; h <= 2450; h += 75)
    for (int j = 0; j <= 8; ++j)
      for (int i = 0; i <= 8; ++i) {
        const Localization l = localize(r1, 1023.0 * i / 8, 1023.0 * j / 8, h);
        ASSERT_TRUE(l.ok());
        const Eigen::Vector2d q = r2.project(l.lon, l.lat, h);
        x1.push_back(1023.0 * i / 8), y1.push_back(1023.0 * j / 8), x2.push_back(q.x()), y2.push_back(q.y());
        lon0.push_back(l.lon), lat0.push_back(l.lat), h0.push_back(h);
      }
  const std::size_t n = x1.size();
  std::vector<double> lon(n), lat(n), h(n), res(n);
  const TriangulationSummary s = triangulate_many(r1, r2, x1, y1, x2, y2, lon, lat, h, res);
  EXPECT_EQ(s.converged, static_cast<i64>(n));
  double worst_h = 0, worst_deg = 0;
  for (std::size_t i = 0; i < n; ++i) {
    worst_h = std::max(worst_h, std::abs(h[i] - h0[i]));
    worst_deg = std::max({worst_deg, std::abs(lon[i] - lon0[i]), std::abs(lat[i] - lat0[i])});
  }
  std::printf("triangulation round trip over %zu points: max |dh| %.3g m, max |dlonlat| %.3g deg, max residual %.3g px\n",
              n, worst_h, worst_deg, s.max_residual_px);
  EXPECT_LT(worst_h, 1e-5);
  EXPECT_LT(worst_deg, 1e-10);
  EXPECT_LT(s.max_residual_px, 1e-7);
}

TEST(Triangulation, ResidualMeasuresTheEpipolarMismatch) {
  const RpcModel r1 = read_rpc(testing::pleiades(1)), r2 = read_rpc(testing::pleiades(2));
  const Localization l = localize(r1, 400, 600, 2300);
  ASSERT_TRUE(l.ok());
  const Eigen::Vector2d q = r2.project(l.lon, l.lat, 2300);
  const Triangulation exact = triangulate(r1, r2, {400, 600}, q);
  ASSERT_TRUE(exact.ok());
  EXPECT_NEAR(exact.h, 2300, 1e-5);
  EXPECT_LE(exact.iterations, 6);
  // Move p2 by 2 px: the least-squares point splits the mismatch over the two
  // images, so the residual is a sizeable fraction of the 2 px, not zero.
  const Triangulation off = triangulate(r1, r2, {400, 600}, q + Eigen::Vector2d(0, 2));
  ASSERT_TRUE(off.ok());
  EXPECT_GT(off.residual_px, 0.2);
  EXPECT_LT(off.residual_px, 1.01);
  TriangulationOptions o;
  o.max_iterations = 0;
  EXPECT_THROW(triangulate(r1, r2, {400, 600}, q, o), InputError);
  // The same camera twice: parallel rays, no height.
  const Triangulation same = triangulate(r1, r1, {400, 600}, {400, 600});
  EXPECT_FALSE(same.ok());
  EXPECT_EQ(same.status, TriangulationStatus::Singular);
}

TEST(Triangulation, LocalTriangulatorAgreesWithGaussNewton) {
  // The real pair, linearized once at the centre of a 1000-pixel region and
  // mid height; points over the region and 300 m of heights, exact and with
  // 0.3 px of epipolar mismatch (a residual like a rectification error).
  const RpcModel r1 = read_rpc(testing::pleiades(1)), r2 = read_rpc(testing::pleiades(2));
  const Localization c = localize(r1, 511, 511, 2300);
  ASSERT_TRUE(c.ok());
  const LocalTriangulator local(r1, r2, c.lon, c.lat, 2300);
  double worst_m = 0, worst_res = 0, worst_h = 0;
  int chord_steps = 0, points = 0;
  for (double h = 2150; h <= 2450; h += 50)
    for (int j = 0; j <= 6; ++j)
      for (int i = 0; i <= 6; ++i)
        for (const double mismatch : {0.0, 0.3}) {
          const double x = 1023.0 * i / 6, y = 1023.0 * j / 6;
          const Localization l = localize(r1, x, y, h);
          ASSERT_TRUE(l.ok());
          const Eigen::Vector2d q = r2.project(l.lon, l.lat, h) + Eigen::Vector2d(0, mismatch);
          const Triangulation a = local(x, y, q.x(), q.y());
          const Triangulation b = triangulate(r1, r2, {x, y}, q);
          ASSERT_TRUE(a.ok() && b.ok());
          const double m = std::hypot((a.lon - b.lon) * 111320.0 * std::cos(b.lat * 3.14159265358979 / 180),
                                      (a.lat - b.lat) * 110574.0, a.h - b.h);
          worst_m = std::max(worst_m, m);
          worst_res = std::max(worst_res, std::abs(a.residual_px - b.residual_px));
          if (mismatch == 0) worst_h = std::max(worst_h, std::abs(a.h - h));
          chord_steps = std::max(chord_steps, a.iterations);
          ++points;
        }
  std::printf("local triangulator over %d points: max distance to Gauss-Newton %.3g m, max residual difference "
              "%.3g px, exact points max |dh| %.3g m, at most %d chord evaluations\n",
              points, worst_m, worst_res, worst_h, chord_steps);
  EXPECT_LT(worst_m, 1e-3);
  EXPECT_LT(worst_res, 1e-6);
  EXPECT_LT(worst_h, 1e-4);
  EXPECT_LT(chord_steps, LocalTriangulator::kChordSteps);  // no point needed the Gauss-Newton fallback
  // The same camera twice has no intersection.
  EXPECT_THROW(LocalTriangulator(r1, r1, c.lon, c.lat, 2300), InputError);
}

}  // namespace
}  // namespace tessera::geometry
