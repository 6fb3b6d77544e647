// Tests of ray casting onto a DSM (raycast.hpp) on an analytic scene: flat
// ground at 10 m with a 30 m box building on a 1 m UTM grid, seen by an RPC
// whose rays lean 31 degrees from the vertical toward the east. Exact answers:
// ground and roof hits, a hit on the bilinear wall, a ray grazing the roof
// edge that lands on the ground beyond it, a ray into a gap (Gap unfilled, the
// ground once filled), a miss, and the GeoTIFF reader.
#include "tessera/geometry/raycast.hpp"

#include <cpl_string.h>
#include <gdal.h>
#include <gtest/gtest.h>
#include <ogr_srs_api.h>

#include <cmath>
#include <cstdio>

#include "tessera/core/error.hpp"
#include "test_data.hpp"

namespace tessera::geometry {
namespace {

constexpr double kLean = 0.6;  // horizontal metres east per metre up along a ray

struct Scene {
  UtmProjection utm{utm_zone_for(55.65, -21.23)};
  Dsm dsm;
  RpcModel rpc;

  Scene() {
    double ec, nc;
    utm.to_utm(55.65, -21.23, ec, nc);
    dsm.zone = utm.zone();
    dsm.dx = 1, dsm.dy = -1;
    dsm.e0 = std::round(ec) - 200, dsm.n0 = std::round(nc) + 200;
    dsm.heights = Image<float>(400, 400, 10.0f);
    for (i64 j = 150; j < 250; ++j)
      for (i64 i = 150; i < 250; ++i) dsm.heights(i, j) = 30.0f;
    // An RPC linear in lon/lat/h: for a fixed image point, going up moves the
    // ground trace east by kLean per metre.
    rpc.lon_off = 55.65, rpc.lat_off = -21.23, rpc.height_off = 20;
    rpc.lon_scale = 0.01, rpc.lat_scale = 0.01, rpc.height_scale = 500;
    rpc.samp_off = 2000, rpc.line_off = 2000, rpc.samp_scale = 2000, rpc.line_scale = 2000;
    double e1, n1;
    utm.to_utm(55.66, -21.23, e1, n1);
    const double metres_per_lon_unit = std::hypot(e1 - ec, n1 - nc);
    rpc.samp_num[1] = 1, rpc.samp_num[3] = -kLean * 500 / metres_per_lon_unit;
    rpc.line_num[2] = -1;
    rpc.samp_den[0] = 1, rpc.line_den[0] = 1;
    validate(rpc, "synthetic scene RPC");
  }
  // Image point whose ray passes through cell coordinates (i, j) at height h.
  Eigen::Vector2d image_point(double i, double j, double h) const {
    double lon, lat;
    utm.to_wgs84(dsm.e0 + i * dsm.dx, dsm.n0 + j * dsm.dy, lon, lat);
    return rpc.project(lon, lat, h);
  }
  RayHit cast(double i, double j, double h, const Dsm* other = nullptr) const {
    const Eigen::Vector2d p = image_point(i, j, h);
    return raycast(rpc, other ? *other : dsm, utm, p.x(), p.y());
  }
  double cell_i(const RayHit& r) const { return (r.easting - dsm.e0) / dsm.dx; }
};

TEST(Raycast, GroundRoofAndWall) {
  const Scene s;
  const RayHit ground = s.cast(50.3, 60.0, 10);
  ASSERT_EQ(ground.status, RaycastStatus::Hit) << to_string(ground.status);
  EXPECT_NEAR(ground.h, 10.0, 0.01);
  EXPECT_NEAR(s.cell_i(ground), 50.3, 0.01);
  const RayHit roof = s.cast(200.2, 200.0, 30);
  ASSERT_TRUE(roof.ok());
  EXPECT_NEAR(roof.h, 30.0, 0.01);
  EXPECT_NEAR(s.cell_i(roof), 200.2, 0.01);
  // The east wall is the bilinear ramp between cell centres 249 (30 m) and
  // 250 (10 m); a ray from the east meets it at 20 m at i = 249.5.
  const RayHit wall = s.cast(249.5, 200.0, 20);
  ASSERT_TRUE(wall.ok());
  EXPECT_NEAR(wall.h, 20.0, 0.01);
  EXPECT_NEAR(s.cell_i(wall), 249.5, 0.01);
  std::printf("ground hit %.4f m after %d steps; roof %.4f m; wall %.4f m\n", ground.h, ground.steps, roof.h, wall.h);
}

TEST(Raycast, RayGrazingTheRoofEdgeLandsOnTheGround) {
  const Scene s;
  // At 30 m the ray is 0.1 m west of the roof's west edge (i = 150), where the
  // wall ramp is at 28 m; going down it moves west, stays above the ramp and
  // meets the ground 20 m lower, 12 m further west.
  const RayHit graze = s.cast(149.9, 200.0, 30);
  ASSERT_TRUE(graze.ok());
  EXPECT_NEAR(graze.h, 10.0, 0.01);
  EXPECT_NEAR(s.cell_i(graze), 149.9 - 20 * kLean, 0.02);
  // 0.2 m further east the same height is on the roof: hit at 30 m.
  const RayHit on_roof = s.cast(150.1, 200.0, 30);
  ASSERT_TRUE(on_roof.ok());
  EXPECT_NEAR(on_roof.h, 30.0, 0.01);
  // The highest intersection: the ground at i = 145, just west of the
  // building, is hidden by it; its ray is at i = 157 at roof height.
  const RayHit hidden = s.cast(145.0, 200.0, 10);
  ASSERT_TRUE(hidden.ok());
  EXPECT_NEAR(hidden.h, 30.0, 0.01);
  EXPECT_NEAR(s.cell_i(hidden), 145.0 + 20 * kLean, 0.02);
}

TEST(Raycast, GapIsReportedThenBridged) {
  const Scene s;
  Dsm holes;
  holes.zone = s.dsm.zone, holes.e0 = s.dsm.e0, holes.n0 = s.dsm.n0, holes.dx = 1, holes.dy = -1;
  holes.heights = s.dsm.heights.clone();
  for (i64 j = 40; j < 61; ++j)
    for (i64 i = 60; i < 65; ++i) holes.heights(i, j) = std::numeric_limits<float>::quiet_NaN();
  const RayHit into_gap = s.cast(62.0, 50.0, 10, &holes);
  EXPECT_EQ(into_gap.status, RaycastStatus::Gap);
  EXPECT_FALSE(into_gap.ok());
  EXPECT_EQ(fill_gaps(holes), 5 * 21);
  const RayHit bridged = s.cast(62.0, 50.0, 10, &holes);
  ASSERT_TRUE(bridged.ok());
  EXPECT_NEAR(bridged.h, 10.0, 0.01);
  // A gap on the wall is bridged by the row/column average: between the roof
  // (30) and the ground (10) the filled cells lie strictly between the two.
  Dsm wall_gap;
  wall_gap.zone = s.dsm.zone, wall_gap.e0 = s.dsm.e0, wall_gap.n0 = s.dsm.n0, wall_gap.dx = 1, wall_gap.dy = -1;
  wall_gap.heights = s.dsm.heights.clone();
  for (i64 i = 247; i < 253; ++i) wall_gap.heights(i, 200) = std::numeric_limits<float>::quiet_NaN();
  fill_gaps(wall_gap);
  EXPECT_GT(wall_gap.heights(250, 200), 10.0f);
  EXPECT_LT(wall_gap.heights(248, 200), 30.0f);
}

TEST(Raycast, MissOutsideTheDsm) {
  const Scene s;
  const RayHit miss = s.cast(-50.0, 200.0, 10);
  EXPECT_EQ(miss.status, RaycastStatus::Miss);
  const UtmProjection other(UtmZone{39, false});
  const Eigen::Vector2d p = s.image_point(50, 50, 10);
  EXPECT_THROW(raycast(s.rpc, s.dsm, other, p.x(), p.y()), InputError);
}

TEST(Raycast, ReadsAUtmGeoTiffDsm) {
  const Scene s;
  const auto dir = test::scratch_dir("dsm");
  const auto path = dir / "dsm.tif";
  GDALAllRegister();
  GDALDatasetH ds = GDALCreate(GDALGetDriverByName("GTiff"), path.c_str(), 400, 400, 1, GDT_Float32, nullptr);
  ASSERT_NE(ds, nullptr);
  double gt[6] = {s.dsm.e0 - 0.5, 1, 0, s.dsm.n0 + 0.5, 0, -1};
  GDALSetGeoTransform(ds, gt);
  OGRSpatialReferenceH srs = OSRNewSpatialReference(nullptr);
  OSRImportFromEPSG(srs, 32740);
  GDALSetSpatialRef(ds, srs);
  OSRDestroySpatialReference(srs);
  Image<float> copy = s.dsm.heights.clone();
  copy(5, 7) = -9999;
  GDALSetRasterNoDataValue(GDALGetRasterBand(ds, 1), -9999);
  ASSERT_EQ(GDALRasterIO(GDALGetRasterBand(ds, 1), GF_Write, 0, 0, 400, 400, copy.data(), 400, 400, GDT_Float32, 0, 0),
            CE_None);
  GDALClose(ds);
  const Dsm read = read_dsm(path);
  EXPECT_EQ(read.zone, s.dsm.zone);
  EXPECT_DOUBLE_EQ(read.e0, s.dsm.e0);
  EXPECT_DOUBLE_EQ(read.n0, s.dsm.n0);
  EXPECT_TRUE(std::isnan(read.heights(5, 7)));
  EXPECT_EQ(read.heights(200, 200), 30.0f);
  EXPECT_DOUBLE_EQ(read.sample(s.dsm.e0 + 100.25, s.dsm.n0 - 100.5), 10.0);
  EXPECT_THROW(read_dsm(dir / "missing.tif"), InputError);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace tessera::geometry
