// Tests of RPC triangulation (triangulation.hpp): round trips on the real
// Pleiades pair (ground point -> both images -> triangulate -> same point),
// residuals of perturbed matches, and the failure status.
#include "tessera/geometry/triangulation.hpp"

#include <gtest/gtest.h>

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

}  // namespace
}  // namespace tessera::geometry
