// Tests of LocalFrame (local_frame.hpp): geodetic <-> ECEF <-> ENU round
// trips, known ECEF values, and the local metric Jacobian.
#include "tessera/geometry/local_frame.hpp"

#include <gtest/gtest.h>

namespace tessera::geometry {
namespace {

TEST(LocalFrame, EcefOfKnownPoints) {
  // On the equator at the prime meridian: x = semi-major axis + h.
  const Eigen::Vector3d p = geodetic_to_ecef(0, 0, 100);
  EXPECT_NEAR(p.x(), 6378137.0 + 100, 1e-6);
  EXPECT_NEAR(p.y(), 0, 1e-6);
  EXPECT_NEAR(p.z(), 0, 1e-6);
  // At the north pole: z = semi-minor axis.
  EXPECT_NEAR(geodetic_to_ecef(0, 90, 0).z(), 6356752.314245, 1e-5);
}

TEST(LocalFrame, GeodeticRoundTrip) {
  for (double lat : {-80.0, -21.23, 0.0, 45.0, 89.0})
    for (double h : {-100.0, 2300.0, 8000.0}) {
      const Eigen::Vector3d g = ecef_to_geodetic(geodetic_to_ecef(55.7, lat, h));
      EXPECT_NEAR(g[0], 55.7, 1e-12);
      EXPECT_NEAR(g[1], lat, 1e-12);
      EXPECT_NEAR(g[2], h, 1e-7);
    }
}

TEST(LocalFrame, EnuAxesAndRoundTrip) {
  const LocalFrame f(55.65, -21.23, 2300);
  EXPECT_LT(f.to_enu(55.65, -21.23, 2300).norm(), 1e-8);
  // Going up 10 m is +U; a small step east is +E; north is +N.
  const Eigen::Vector3d up = f.to_enu(55.65, -21.23, 2310);
  EXPECT_NEAR(up.z(), 10, 1e-8);
  EXPECT_NEAR(up.head<2>().norm(), 0, 1e-8);
  EXPECT_GT(f.to_enu(55.651, -21.23, 2300).x(), 100);
  EXPECT_GT(f.to_enu(55.65, -21.229, 2300).y(), 100);
  const Eigen::Vector3d e(1234.5, -2345.25, 150);
  const Eigen::Vector3d back = f.to_enu(f.to_geodetic(e));
  EXPECT_LT((back - e).norm(), 1e-7);
  // The Jacobian matches small finite steps (first order).
  const Eigen::Matrix3d d = f.geodetic_per_enu_at_origin();
  const Eigen::Vector3d g = f.to_geodetic(Eigen::Vector3d(0.5, 0.25, 0.125));
  EXPECT_NEAR(g[0] - 55.65, d(0, 0) * 0.5, 1e-11);
  EXPECT_NEAR(g[1] + 21.23, d(1, 1) * 0.25, 1e-11);
  EXPECT_NEAR(g[2] - 2300, 0.125, 1e-6);
}

}  // namespace
}  // namespace tessera::geometry
