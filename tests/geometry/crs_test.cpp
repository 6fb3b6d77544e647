// Tests of the analytic WGS84 <-> UTM (crs.hpp): the zone rule with the
// Norway and Svalbard exceptions at every boundary, known coordinates, round
// trips (also 6 degrees off the central meridian, where the widened zones
// reach), agreement with PROJ through raster::CrsTransform, and errors.
#include "tessera/geometry/crs.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

#include "tessera/core/error.hpp"
#include "tessera/raster/crs.hpp"

namespace tessera::geometry {
namespace {

int zone_of(double lon, double lat) { return utm_zone_for(lon, lat).number; }

TEST(Crs, StandardZones) {
  EXPECT_EQ(utm_zone_for(55.65, -21.23), (UtmZone{40, false}));  // La Reunion
  EXPECT_EQ(utm_zone_for(55.65, -21.23).epsg(), 32740);
  EXPECT_EQ(utm_zone_for(55.65, -21.23).name(), "40S");
  EXPECT_EQ(utm_zone_for(-81.66, 30.32), (UtmZone{17, true}));  // Jacksonville
  EXPECT_EQ(utm_zone_for(-0.1, 51.5), (UtmZone{30, true}));
  EXPECT_EQ(utm_zone_for(0.0, 51.5), (UtmZone{31, true}));
  EXPECT_EQ(utm_zone_for(-180.0, 10), (UtmZone{1, true}));
  EXPECT_EQ(utm_zone_for(180.0, 10), (UtmZone{1, true}));  // = -180
  EXPECT_EQ(utm_zone_for(179.99, 10), (UtmZone{60, true}));
  EXPECT_EQ(utm_zone_for(365.0, 10), (UtmZone{31, true}));  // longitudes wrap
  EXPECT_EQ(utm_zone_for(10.0, 0.0), (UtmZone{32, true}));  // the equator is north
  EXPECT_EQ(utm_zone_for(10.0, -1e-9), (UtmZone{32, false}));
  EXPECT_EQ(utm_zone_for(10.0, -80.0), (UtmZone{32, false}));
  EXPECT_EQ(UtmZone{32}.central_meridian_deg(), 9.0);
}

TEST(Crs, NorwayExceptionAtItsBoundaries) {
  // Band V (56 <= lat < 64): zone 32 covers 3 <= lon < 12.
  EXPECT_EQ(zone_of(2.999, 60.0), 31);
  EXPECT_EQ(zone_of(3.0, 60.0), 32);
  EXPECT_EQ(zone_of(5.0, 60.0), 32);
  EXPECT_EQ(zone_of(11.999, 60.0), 32);
  EXPECT_EQ(zone_of(12.0, 60.0), 33);
  EXPECT_EQ(zone_of(5.0, 55.999), 31);
  EXPECT_EQ(zone_of(5.0, 56.0), 32);
  EXPECT_EQ(zone_of(5.0, 63.999), 32);
  EXPECT_EQ(zone_of(5.0, 64.0), 31);    // band W: no exception
  EXPECT_EQ(zone_of(5.0, -60.0), 31);   // the southern band is standard
  EXPECT_EQ(zone_of(365.0, 60.0), 32);  // wrapped longitudes too
}

TEST(Crs, SvalbardExceptionAtItsBoundaries) {
  // Band X (72 <= lat <= 84): 31X 0..9, 33X 9..21, 35X 21..33, 37X 33..42.
  EXPECT_EQ(zone_of(10.0, 71.999), 32);  // band W
  EXPECT_EQ(zone_of(10.0, 72.0), 33);
  EXPECT_EQ(zone_of(-0.001, 78.0), 30);
  EXPECT_EQ(zone_of(0.0, 78.0), 31);
  EXPECT_EQ(zone_of(8.999, 78.0), 31);
  EXPECT_EQ(zone_of(9.0, 78.0), 33);
  EXPECT_EQ(zone_of(20.999, 78.0), 33);
  EXPECT_EQ(zone_of(21.0, 78.0), 35);
  EXPECT_EQ(zone_of(32.999, 78.0), 35);
  EXPECT_EQ(zone_of(33.0, 78.0), 37);
  EXPECT_EQ(zone_of(41.999, 78.0), 37);
  EXPECT_EQ(zone_of(42.0, 78.0), 38);
  EXPECT_EQ(zone_of(10.0, 84.0), 33);  // 84 N is the last UTM latitude
  for (int z : {32, 34, 36})
    for (double lon = -0.5; lon < 43; lon += 0.25) EXPECT_NE(zone_of(lon, 80.0), z) << lon;
}

TEST(Crs, OutsideUtmIsAnInputError) {
  EXPECT_THROW(utm_zone_for(0, 84.0001), InputError);
  EXPECT_THROW(utm_zone_for(0, -80.0001), InputError);
  EXPECT_THROW(utm_zone_for(NAN, 10), InputError);
  EXPECT_EQ(utm_zone_from_epsg(32617), (UtmZone{17, true}));
  EXPECT_EQ(utm_zone_from_epsg(32760), (UtmZone{60, false}));
  EXPECT_THROW(utm_zone_from_epsg(4326), InputError);
  EXPECT_THROW(utm_zone_from_epsg(32600), InputError);
  EXPECT_THROW(UtmProjection(UtmZone{61, true}), InputError);
  EXPECT_THROW(UtmProjection(UtmZone{0, true}), InputError);
  const UtmProjection p(UtmZone{31, true});
  EXPECT_THROW(p.to_grid(3.0, 90.5), InputError);
  EXPECT_THROW(p.to_geodetic(NAN, 0.0), InputError);
}

TEST(Crs, KnownCoordinates) {
  // On a central meridian: easting 500000; on the equator: northing 0 (north)
  // or 10000000 (south); at 45 deg: 0.9996 times the meridian arc 4984944.378 m.
  const UtmProjection z31n(UtmZone{31, true});
  Eigen::Vector2d en = z31n.to_grid(3.0, 0.0);
  EXPECT_NEAR(en.x(), 500000.0, 1e-6);
  EXPECT_NEAR(en.y(), 0.0, 1e-6);
  en = z31n.to_grid(3.0, 45.0);
  EXPECT_NEAR(en.x(), 500000.0, 1e-6);
  EXPECT_NEAR(en.y(), 0.9996 * 4984944.378, 0.01);
  const UtmProjection z40s(UtmZone{40, false});
  EXPECT_NEAR(z40s.to_grid(57.0, 0.0).y(), 10000000.0, 1e-6);
}

TEST(Crs, BatchEqualsScalarAndRoundTrips) {
  const UtmProjection p(utm_zone_for(55.65, -21.23));
  std::vector<double> x, y;
  for (int i = 0; i < 100; ++i) x.push_back(55.5 + 0.003 * i), y.push_back(-21.4 + 0.004 * i);
  const std::vector<double> x0 = x, y0 = y;
  p.to_grid(x, y);
  for (int i : {0, 17, 99}) {
    const Eigen::Vector2d en = p.to_grid(x0[i], y0[i]);
    EXPECT_EQ(x[i], en.x());
    EXPECT_EQ(y[i], en.y());
  }
  p.to_geodetic(x, y);
  for (int i = 0; i < 100; ++i) {
    EXPECT_NEAR(x[i], x0[i], 1e-10);
    EXPECT_NEAR(y[i], y0[i], 1e-10);
  }
  std::vector<double> short_y(3);
  EXPECT_THROW(p.to_grid(x, short_y), InputError);
  std::vector<double> bad_x = {55.6, 55.7}, bad_y = {-21.3, NAN};
  try {
    p.to_grid(bad_x, bad_y);
    ADD_FAILURE() << "a NaN latitude must be an InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("point 1 of 2"), std::string::npos) << e.what();
  }
}

// The points of a zone the tests compare: latitudes across the band, and
// longitudes out to 6 degrees from the central meridian (the widest the
// Norway and Svalbard zones reach).
std::vector<Eigen::Vector2d> zone_points(const UtmZone& z, std::initializer_list<double> lats) {
  std::vector<Eigen::Vector2d> out;
  for (double lat : lats)
    for (double dlon : {-6.0, -4.5, -3.0, -1.2, 0.0, 0.7, 2.95, 4.0, 6.0})
      out.emplace_back(z.central_meridian_deg() + dlon, z.north ? lat : -lat);
  return out;
}

struct ZoneCase {
  UtmZone zone;
  std::initializer_list<double> lats;
};

TEST(Crs, RoundTripsOutToSixDegreesFromTheCentralMeridian) {
  double worst_m = 0, worst_deg = 0;
  for (const ZoneCase& c : {ZoneCase{{31, true}, {56.0, 60.0, 63.99}}, ZoneCase{{32, true}, {56.0, 60.0, 63.99}},
                            ZoneCase{{33, true}, {72.0, 78.0, 84.0}}, ZoneCase{{37, true}, {72.0, 80.0, 84.0}},
                            ZoneCase{{18, false}, {0.0, 33.9, 79.9}}, ZoneCase{{40, true}, {0.0, 21.2, 45.0}}}) {
    const UtmProjection p(c.zone);
    for (const Eigen::Vector2d& g : zone_points(c.zone, c.lats)) {
      const Eigen::Vector2d en = p.to_grid(g.x(), g.y());
      const Eigen::Vector2d back = p.to_geodetic(en.x(), en.y());
      worst_deg = std::max(worst_deg, (back - g).cwiseAbs().maxCoeff());
      worst_m = std::max(worst_m, (p.to_grid(back.x(), back.y()) - en).norm());
    }
  }
  EXPECT_LT(worst_deg, 1e-11);
  EXPECT_LT(worst_m, 1e-8);
}

// Against PROJ (OGR, raster::CrsTransform to EPSG:326zz / 327zz), forward and
// inverse, over the same points.
TEST(Crs, LocalModelAgreesWithTheSeriesNearItsPoint) {
  // At the equator, mid latitudes and far north, on and 3 degrees off the
  // central meridian.
  double worst_300 = 0, worst_1000 = 0, inverse_300 = 0, inverse_1000 = 0;
  for (const double lat : {0.5, 30.32, 45.0, 71.0})
    for (const double dlon : {0.0, 3.0}) {
      const UtmZone zone = utm_zone_for(-81.0 + dlon, lat);
      const UtmProjection utm(zone);
      const double lon = zone.central_meridian_deg() + dlon - 0.1;
      const LocalUtmModel model = utm.local_model(lon, lat);
      const double deg_lat = 1.0 / 110574.0, deg_lon = deg_lat / std::cos(lat * 3.14159265358979 / 180);
      for (const double r : {300.0, 1000.0})
        for (int k = 0; k < 16; ++k) {
          const double a = k * 3.14159265358979 / 8;
          const double l = lon + r * std::cos(a) * deg_lon, p = lat + r * std::sin(a) * deg_lat;
          const double err = (model.to_grid(l, p) - utm.to_grid(l, p)).norm();
          (r < 500 ? worst_300 : worst_1000) = std::max(r < 500 ? worst_300 : worst_1000, err);
          // The model's inverse, in metres on the ground, against the series' inverse.
          const Eigen::Vector2d en = utm.to_grid(l, p);
          const Eigen::Vector2d back = model.to_geodetic(en.x(), en.y()) - utm.to_geodetic(en.x(), en.y());
          const double inverse_err = std::hypot(back.x() / deg_lon, back.y() / deg_lat);
          (r < 500 ? inverse_300 : inverse_1000) = std::max(r < 500 ? inverse_300 : inverse_1000, inverse_err);
        }
    }
  std::printf("local UTM model: worst %.3g m at 300 m, %.3g m at 1000 m; inverse %.3g m, %.3g m\n", worst_300,
              worst_1000, inverse_300, inverse_1000);
  EXPECT_LT(worst_300, 2e-6);
  EXPECT_LT(worst_1000, 1e-4);
  EXPECT_LT(inverse_300, 3e-6);
  EXPECT_LT(inverse_1000, 1.5e-4);
}

TEST(Crs, AgreesWithProj) {
  double worst_forward = 0, worst_inverse = 0;
  for (const ZoneCase& c : {ZoneCase{{31, true}, {56.0, 60.0, 63.99}}, ZoneCase{{32, true}, {56.0, 60.0, 63.99}},
                            ZoneCase{{33, true}, {72.0, 78.0, 84.0}}, ZoneCase{{37, true}, {72.0, 80.0, 84.0}},
                            ZoneCase{{18, false}, {0.0, 33.9, 79.9}}, ZoneCase{{40, true}, {0.0, 21.2, 45.0}}}) {
    const UtmProjection p(c.zone);
    const raster::CrsTransform proj("EPSG:" + std::to_string(c.zone.epsg()), "crs_test");
    const std::vector<Eigen::Vector2d> pts = zone_points(c.zone, c.lats);
    std::vector<double> x, y;
    for (const Eigen::Vector2d& g : pts) x.push_back(g.x()), y.push_back(g.y());
    ASSERT_EQ(proj.from_wgs84(x, y), pts.size());
    for (std::size_t i = 0; i < pts.size(); ++i) {
      const Eigen::Vector2d en = p.to_grid(pts[i].x(), pts[i].y());
      worst_forward = std::max(worst_forward, std::hypot(en.x() - x[i], en.y() - y[i]));
    }
    // Inverse: PROJ's easting/northing back through ours, compared in metres.
    std::vector<double> lon(x), lat(y);
    ASSERT_EQ(proj.to_wgs84(lon, lat), pts.size());
    for (std::size_t i = 0; i < pts.size(); ++i) {
      const Eigen::Vector2d ll = p.to_geodetic(x[i], y[i]);
      const Eigen::Matrix2d j = p.jacobian(ll.x(), ll.y());
      worst_inverse = std::max(worst_inverse, (j * Eigen::Vector2d(ll.x() - lon[i], ll.y() - lat[i])).norm());
    }
  }
  // Measured: 2e-7 m both ways.
  std::printf("UTM vs PROJ: forward %.3g m, inverse %.3g m\n", worst_forward, worst_inverse);
  EXPECT_LT(worst_forward, 2e-6);
  EXPECT_LT(worst_inverse, 2e-6);
}

}  // namespace
}  // namespace tessera::geometry
