// WGS84 conversions of the synthetic AOI generator (geodetic <-> ECEF, ENU),
// checked for self-consistency. Its UTM is crs.hpp's (crs_test.cpp).
#include <gtest/gtest.h>

#include <Eigen/LU>

#include "tessera/core/error.hpp"
#include "tessera/geometry/synth/wgs84.hpp"

namespace tessera::geometry::synth {
namespace {

TEST(SynthWgs84, EcefRoundTripFromGroundToOrbit) {
  double worst = 0;
  for (double lat : {-84.0, -45.5, -0.3, 0.0, 12.25, 39.1, 70.0, 89.9})
    for (double lon : {-179.9, -77.0, 0.0, 2.3, 135.0})
      for (double h : {-400.0, 0.0, 2300.0, 617000.0}) {
        const Geodetic g{lon, lat, h};
        const Geodetic back = ecef_to_geodetic(geodetic_to_ecef(g));
        const double err = (geodetic_to_ecef(back) - geodetic_to_ecef(g)).norm();
        worst = std::max(worst, err);
        EXPECT_NEAR(back.height, h, 1e-8);
      }
  EXPECT_LT(worst, 1e-8);
}

TEST(SynthWgs84, EnuBasisIsOrthonormalAndUpIsTheNormal) {
  const Eigen::Matrix3d m = enu_basis(-77.0, 39.0);
  EXPECT_LT((m.transpose() * m - Eigen::Matrix3d::Identity()).norm(), 1e-14);
  EXPECT_NEAR(m.determinant(), 1.0, 1e-14);
  // Moving up along the normal changes only the height.
  const Geodetic g{-77.0, 39.0, 10.0};
  const Geodetic up = ecef_to_geodetic(geodetic_to_ecef(g) + 5.0 * m.col(2));
  EXPECT_NEAR(up.height, 15.0, 1e-8);
  EXPECT_NEAR(up.lat_deg, 39.0, 1e-12);
}

TEST(SynthWgs84, BadInputIsAnInputError) {
  EXPECT_THROW(geodetic_to_ecef(Geodetic{0, 91, 0}), InputError);
  EXPECT_THROW(enu_basis(0, -90.5), InputError);
}

}  // namespace
}  // namespace tessera::geometry::synth
