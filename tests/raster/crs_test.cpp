// CRS transforms through OGR (crs.hpp): known UTM coordinates, longitude
// first whatever the EPSG axis order, round trips, points PROJ cannot
// transform, describe_crs on UTM and geographic CRSs, the UTM zone WKT, and
// the errors, which name the source.
#include "tessera/raster/crs.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <vector>

#include "tessera/core/error.hpp"
#include "input_error.hpp"

using namespace tessera;
using namespace tessera::raster;

namespace {

using tessera::testing::input_error;

TEST(CrsTransform, UtmKnownPointsLongitudeFirst) {
  const CrsTransform utm("EPSG:32631", "test");
  // On the central meridian (3 E) at the equator: (500000, 0).
  double x = 3.0, y = 0.0;
  ASSERT_TRUE(utm.from_wgs84(x, y));
  EXPECT_NEAR(x, 500000.0, 1e-6);
  EXPECT_NEAR(y, 0.0, 1e-6);
  // At 45 N: 0.9996 times the meridian arc (4984944.378 m).
  x = 3.0, y = 45.0;
  ASSERT_TRUE(utm.from_wgs84(x, y));
  EXPECT_NEAR(x, 500000.0, 1e-6);
  EXPECT_NEAR(y, 0.9996 * 4984944.378, 0.01);
  // EPSG:4326 itself is latitude first by the authority; here x stays the longitude.
  const CrsTransform geo("EPSG:4326", "test");
  x = 55.5, y = -21.25;
  ASSERT_TRUE(geo.from_wgs84(x, y));
  EXPECT_DOUBLE_EQ(x, 55.5);
  EXPECT_DOUBLE_EQ(y, -21.25);
}

TEST(CrsTransform, RoundTripFromWkt) {
  const CrsTransform t(utm_zone_wkt(40, false), "reunion.tif");
  std::vector<double> x, y;
  for (int i = 0; i < 50; ++i) x.push_back(55.2 + 0.01 * i), y.push_back(-21.4 + 0.008 * i);
  const std::vector<double> x0 = x, y0 = y;
  EXPECT_EQ(t.from_wgs84(x, y), 50u);
  for (int i = 0; i < 50; ++i) {
    EXPECT_GT(x[i], 300000.0);
    EXPECT_GT(y[i], 7500000.0);  // southern hemisphere: 10000 km false northing
  }
  EXPECT_EQ(t.to_wgs84(x, y), 50u);
  for (int i = 0; i < 50; ++i) {
    EXPECT_NEAR(x[i], x0[i], 1e-10);
    EXPECT_NEAR(y[i], y0[i], 1e-10);
  }
  std::vector<double> short_y(3);
  EXPECT_NE(input_error([&] { t.from_wgs84(x, short_y); }).find("reunion.tif"), std::string::npos);
}

TEST(CrsTransform, PointsProjCannotTransformComeBackNan) {
  const CrsTransform utm("EPSG:32631", "test");
  std::vector<double> x = {3.0, 3.0, std::numeric_limits<double>::quiet_NaN(), 4.0};
  std::vector<double> y = {10.0, 95.0, 10.0, 20.0};
  EXPECT_EQ(utm.from_wgs84(x, y), 2u);
  EXPECT_TRUE(std::isfinite(x[0]) && std::isfinite(y[0]));
  EXPECT_TRUE(std::isnan(x[1]) && std::isnan(y[1]));
  EXPECT_TRUE(std::isnan(x[2]) && std::isnan(y[2]));
  EXPECT_TRUE(std::isfinite(x[3]) && std::isfinite(y[3]));
}

TEST(CrsTransform, DescribeUtmAndGeographic) {
  const CrsInfo s = describe_crs(utm_zone_wkt(40, false), "dsm.tif");
  EXPECT_TRUE(s.projected);
  EXPECT_FALSE(s.geographic);
  EXPECT_EQ(s.utm_zone, 40);
  EXPECT_FALSE(s.utm_north);
  EXPECT_EQ(s.epsg, 32740);
  EXPECT_EQ(s.geographic_epsg, 4326);
  EXPECT_EQ(s.name, "WGS 84 / UTM zone 40S");
  const CrsInfo n = describe_crs("EPSG:32617", "x");
  EXPECT_EQ(n.utm_zone, 17);
  EXPECT_TRUE(n.utm_north);
  const CrsInfo g = describe_crs("EPSG:4326", "x");
  EXPECT_TRUE(g.geographic);
  EXPECT_EQ(g.utm_zone, 0);
  EXPECT_EQ(g.epsg, 4326);
  // A transverse Mercator that is not UTM (British National Grid, OSGB36).
  const CrsInfo bng = describe_crs("EPSG:27700", "x");
  EXPECT_TRUE(bng.projected);
  EXPECT_EQ(bng.utm_zone, 0);
  EXPECT_EQ(bng.geographic_epsg, 4277);
}

TEST(CrsTransform, UtmZoneWkt) {
  const std::string wkt = utm_zone_wkt(31, true);
  EXPECT_NE(wkt.find("UTM zone 31N"), std::string::npos);
  EXPECT_NE(wkt.find("\"EPSG\",\"32631\""), std::string::npos);
  EXPECT_EQ(wkt.find('\n'), std::string::npos);
  EXPECT_EQ(CrsTransform(wkt, "x").wkt(), wkt);
  EXPECT_THROW(utm_zone_wkt(0, true), InputError);
  EXPECT_THROW(utm_zone_wkt(61, false), InputError);
}

TEST(CrsTransform, BadDefinitionsNameTheSource) {
  EXPECT_NE(input_error([] { CrsTransform("not a crs", "dem.tif"); }).find("dem.tif"), std::string::npos);
  EXPECT_NE(input_error([] { CrsTransform("", "dem.tif"); }).find("dem.tif"), std::string::npos);
  EXPECT_NE(input_error([] { describe_crs("EPSG:999999", "dsm.tif"); }).find("dsm.tif"), std::string::npos);
}

}  // namespace
