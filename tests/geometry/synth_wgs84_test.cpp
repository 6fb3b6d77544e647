// WGS84 conversions and the UTM projection of the synthetic AOI generator,
// checked for self-consistency and against GDAL/PROJ.
#include <gtest/gtest.h>
#include <ogr_spatialref.h>

#include <Eigen/LU>

#include <memory>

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

TEST(SynthWgs84, UtmMatchesProj) {
  OGRSpatialReference wgs, utm;
  wgs.importFromEPSG(4326);
  wgs.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  double worst = 0, worst_inverse = 0;
  for (double lat : {-33.9, 0.5, 39.05, 64.0})
    for (double dlon : {-2.9, -0.5, 0.0, 1.7, 2.95}) {
      const UtmZone zone = utm_zone_of(-75.0 + 0.01, lat);
      EXPECT_EQ(zone.number, 18);
      const double lon = zone.central_meridian_deg() + dlon;
      utm.importFromEPSG(zone.epsg());
      utm.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
      std::unique_ptr<OGRCoordinateTransformation> ct(OGRCreateCoordinateTransformation(&wgs, &utm));
      ASSERT_TRUE(ct);
      double x = lon, y = lat;
      ASSERT_TRUE(ct->Transform(1, &x, &y));
      const UtmProjection proj(zone);
      const Eigen::Vector2d en = proj.to_grid(lon, lat);
      worst = std::max(worst, std::hypot(en.x() - x, en.y() - y));
      const Eigen::Vector2d back = proj.to_geodetic(en.x(), en.y());
      const Eigen::Vector2d en2 = proj.to_grid(back.x(), back.y());
      worst_inverse = std::max(worst_inverse, (en2 - en).norm());
    }
  // Krueger series to n^4 against PROJ's 6th-order series: measured 3.8e-5 m
  // at 3 deg from the central meridian.
  EXPECT_LT(worst, 1e-4);
  EXPECT_LT(worst_inverse, 1e-8);
}

TEST(SynthWgs84, BadInputIsAnInputError) {
  EXPECT_THROW(geodetic_to_ecef(Geodetic{0, 91, 0}), InputError);
  EXPECT_THROW(UtmProjection(UtmZone{61, true}), InputError);
  EXPECT_EQ(utm_zone_of(179.99, 10).number, 60);
  EXPECT_EQ(utm_zone_of(-180.0, -10).number, 1);
  EXPECT_EQ(utm_zone_of(-180.0, -10).epsg(), 32701);
}

}  // namespace
}  // namespace tessera::geometry::synth
