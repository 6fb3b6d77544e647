// Tests of the WGS84 <-> UTM conversions (crs.hpp): zone selection with its
// exceptions, known coordinates, round trips, and errors.
#include "tessera/geometry/crs.hpp"

#include <gtest/gtest.h>

#include <vector>

#include "tessera/core/error.hpp"

namespace tessera::geometry {
namespace {

TEST(Crs, ZoneSelection) {
  EXPECT_EQ(utm_zone_for(55.65, -21.23), (UtmZone{40, false}));  // La Reunion
  EXPECT_EQ(utm_zone_for(55.65, -21.23).epsg(), 32740);
  EXPECT_EQ(utm_zone_for(-0.1, 51.5), (UtmZone{30, true}));
  EXPECT_EQ(utm_zone_for(0.1, 51.5), (UtmZone{31, true}));
  EXPECT_EQ(utm_zone_for(-180.0, 10), (UtmZone{1, true}));
  EXPECT_EQ(utm_zone_for(179.99, 10), (UtmZone{60, true}));
  EXPECT_EQ(utm_zone_for(5.0, 60.0).zone, 32);   // Norway
  EXPECT_EQ(utm_zone_for(10.0, 78.0).zone, 33);  // Svalbard
  EXPECT_EQ(utm_zone_from_epsg(32617), (UtmZone{17, true}));
  EXPECT_THROW(utm_zone_for(0, 85), InputError);
  EXPECT_THROW(utm_zone_from_epsg(4326), InputError);
}

TEST(Crs, KnownCoordinates) {
  // On a central meridian: easting 500000; on the equator: northing 0 (north)
  // or 10000000 (south); at 45 deg: 0.9996 times the meridian arc 4984944.378 m.
  const UtmProjection z31n(UtmZone{31, true});
  double e, n;
  z31n.to_utm(3.0, 0.0, e, n);
  EXPECT_NEAR(e, 500000.0, 1e-6);
  EXPECT_NEAR(n, 0.0, 1e-6);
  z31n.to_utm(3.0, 45.0, e, n);
  EXPECT_NEAR(e, 500000.0, 1e-6);
  EXPECT_NEAR(n, 0.9996 * 4984944.378, 0.01);
  const UtmProjection z40s(UtmZone{40, false});
  z40s.to_utm(57.0, 0.0, e, n);
  EXPECT_NEAR(n, 10000000.0, 1e-6);
}

TEST(Crs, VectorizedRoundTrip) {
  const UtmProjection p(utm_zone_for(55.65, -21.23));
  std::vector<double> x, y;
  for (int i = 0; i < 100; ++i) x.push_back(55.5 + 0.003 * i), y.push_back(-21.4 + 0.004 * i);
  const std::vector<double> x0 = x, y0 = y;
  p.to_utm(x, y);
  double e, n;
  p.to_utm(x0[17], y0[17], e, n);
  EXPECT_EQ(x[17], e);
  EXPECT_EQ(y[17], n);
  p.to_wgs84(x, y);
  for (int i = 0; i < 100; ++i) {
    EXPECT_NEAR(x[i], x0[i], 1e-10);
    EXPECT_NEAR(y[i], y0[i], 1e-10);
  }
  std::vector<double> short_y(3);
  EXPECT_THROW(p.to_utm(x, short_y), InputError);
  EXPECT_THROW(UtmProjection(UtmZone{61, true}), InputError);
}

}  // namespace
}  // namespace tessera::geometry
