// Tests of ray casting onto a DSM (raycast.hpp) on an analytic scene: flat
// ground at 10 m with a 30 m box building on a 1 m UTM grid, seen by an RPC
// whose rays lean 31 degrees from the vertical toward the east. Exact answers:
// ground and roof hits, a hit on the bilinear wall, a ray grazing the roof
// edge that lands on the ground beyond it, a ray into a gap (Gap unfilled, the
// ground once filled), a miss, and the GeoTIFF reader; each for both the
// Exact and the Cached method. On a town of boxes with gaps the two methods
// agree to 1 cm, and the batch agrees with single rays for any thread count.
#include "tessera/geometry/raycast.hpp"

#include <cpl_string.h>
#include <gdal.h>
#include <gtest/gtest.h>
#include <ogr_srs_api.h>

#include <cmath>
#include <cstdio>
#include <random>

#include <oneapi/tbb/task_arena.h>

#include "tessera/core/error.hpp"
#include "temp_dir.hpp"

namespace tessera::geometry {
namespace {

constexpr double kLean = 0.6;  // horizontal metres east per metre up along a ray

struct Scene {
  UtmProjection utm{utm_zone_for(55.65, -21.23)};
  Dsm dsm;
  RpcModel rpc;

  Scene() {
    const Eigen::Vector2d c = utm.to_grid(55.65, -21.23);
    const double ec = c.x(), nc = c.y();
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
    const Eigen::Vector2d c1 = utm.to_grid(55.66, -21.23);
    const double metres_per_lon_unit = std::hypot(c1.x() - ec, c1.y() - nc);
    rpc.samp_num[1] = 1, rpc.samp_num[3] = -kLean * 500 / metres_per_lon_unit;
    rpc.line_num[2] = -1;
    rpc.samp_den[0] = 1, rpc.line_den[0] = 1;
    validate(rpc, "synthetic scene RPC");
  }
  // Image point whose ray passes through cell coordinates (i, j) at height h.
  Eigen::Vector2d image_point(double i, double j, double h) const {
    const Eigen::Vector2d g = utm.to_geodetic(dsm.e0 + i * dsm.dx, dsm.n0 + j * dsm.dy);
    return rpc.project(g.x(), g.y(), h);
  }
  RayHit cast(double i, double j, double h, const Dsm* other = nullptr,
              RaycastMethod method = RaycastMethod::Cached) const {
    const Eigen::Vector2d p = image_point(i, j, h);
    RaycastOptions o;
    o.method = method;
    return raycast(rpc, other ? *other : dsm, utm, p.x(), p.y(), o);
  }
  double cell_i(const RayHit& r) const { return (r.easting - dsm.e0) / dsm.dx; }
};

TEST(Raycast, GroundRoofAndWall) {
  const Scene s;
  for (const RaycastMethod method : {RaycastMethod::Exact, RaycastMethod::Cached}) {
  SCOPED_TRACE(to_string(method));
  const RayHit ground = s.cast(50.3, 60.0, 10, nullptr, method);
  ASSERT_EQ(ground.status, RaycastStatus::Hit) << to_string(ground.status);
  EXPECT_NEAR(ground.h, 10.0, 0.01);
  EXPECT_NEAR(s.cell_i(ground), 50.3, 0.01);
  const RayHit roof = s.cast(200.2, 200.0, 30, nullptr, method);
  ASSERT_TRUE(roof.ok());
  EXPECT_NEAR(roof.h, 30.0, 0.01);
  EXPECT_NEAR(s.cell_i(roof), 200.2, 0.01);
  // The east wall is the bilinear ramp between cell centres 249 (30 m) and
  // 250 (10 m); a ray from the east meets it at 20 m at i = 249.5.
  const RayHit wall = s.cast(249.5, 200.0, 20, nullptr, method);
  ASSERT_TRUE(wall.ok());
  EXPECT_NEAR(wall.h, 20.0, 0.01);
  EXPECT_NEAR(s.cell_i(wall), 249.5, 0.01);
  std::printf("ground hit %.4f m after %d steps; roof %.4f m; wall %.4f m\n", ground.h, ground.steps, roof.h, wall.h);
  }
}

TEST(Raycast, RayGrazingTheRoofEdgeLandsOnTheGround) {
  const Scene s;
  for (const RaycastMethod method : {RaycastMethod::Exact, RaycastMethod::Cached}) {
  SCOPED_TRACE(to_string(method));
  // At 30 m the ray is 0.1 m west of the roof's west edge (i = 150), where the
  // wall ramp is at 28 m; going down it moves west, stays above the ramp and
  // meets the ground 20 m lower, 12 m further west.
  const RayHit graze = s.cast(149.9, 200.0, 30, nullptr, method);
  ASSERT_TRUE(graze.ok());
  EXPECT_NEAR(graze.h, 10.0, 0.01);
  EXPECT_NEAR(s.cell_i(graze), 149.9 - 20 * kLean, 0.02);
  // 0.2 m further east the same height is on the roof: hit at 30 m.
  const RayHit on_roof = s.cast(150.1, 200.0, 30, nullptr, method);
  ASSERT_TRUE(on_roof.ok());
  EXPECT_NEAR(on_roof.h, 30.0, 0.01);
  // The highest intersection: the ground at i = 145, just west of the
  // building, is hidden by it; its ray is at i = 157 at roof height.
  const RayHit hidden = s.cast(145.0, 200.0, 10, nullptr, method);
  ASSERT_TRUE(hidden.ok());
  EXPECT_NEAR(hidden.h, 30.0, 0.01);
  EXPECT_NEAR(s.cell_i(hidden), 145.0 + 20 * kLean, 0.02);
  }
}

TEST(Raycast, GapIsReportedThenBridged) {
  const Scene s;
  for (const RaycastMethod method : {RaycastMethod::Exact, RaycastMethod::Cached}) {
  SCOPED_TRACE(to_string(method));
  Dsm holes;
  holes.zone = s.dsm.zone, holes.e0 = s.dsm.e0, holes.n0 = s.dsm.n0, holes.dx = 1, holes.dy = -1;
  holes.heights = s.dsm.heights.clone();
  for (i64 j = 40; j < 61; ++j)
    for (i64 i = 60; i < 65; ++i) holes.heights(i, j) = std::numeric_limits<float>::quiet_NaN();
  const RayHit into_gap = s.cast(62.0, 50.0, 10, &holes, method);
  EXPECT_EQ(into_gap.status, RaycastStatus::Gap);
  EXPECT_FALSE(into_gap.ok());
  EXPECT_EQ(fill_gaps(holes), 5 * 21);
  const RayHit bridged = s.cast(62.0, 50.0, 10, &holes, method);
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
}

TEST(Raycast, WindowedGapFillEqualsTheWholeRasters) {
  // Random heights with random missing runs along rows and columns, some
  // longer than the longest bridged gap, some at the raster's edge.
  const i64 w = 97, h = 83;
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> height(0.0f, 30.0f);
  Image<float> dsm(w, h);
  for (i64 y = 0; y < h; ++y)
    for (i64 x = 0; x < w; ++x) dsm(x, y) = height(rng);
  std::uniform_int_distribution<i64> px(0, w - 1), py(0, h - 1), len(1, 14);
  for (int k = 0; k < 120; ++k) {
    const i64 x = px(rng), y = py(rng), n = len(rng);
    const bool along_row = k % 2 == 0;
    for (i64 m = 0; m < n; ++m) {
      const i64 cx = along_row ? x + m : x, cy = along_row ? y : y + m;
      if (cx < w && cy < h) dsm(cx, cy) = std::numeric_limits<float>::quiet_NaN();
    }
  }
  GapFillOptions o;
  o.max_gap_cells = 6;
  Image<float> whole(w, h);
  const i64 filled_whole = fill_gaps(dsm.view(), whole.view(), o);
  EXPECT_GT(filled_whole, 100);
  // Tiles of out, each from its rect grown by max_gap_cells + 1 (NaN beyond the raster).
  const i64 halo = o.max_gap_cells + 1;
  i64 filled_tiles = 0;
  for (i64 ty = 0; ty < h; ty += 20)
    for (i64 tx = 0; tx < w; tx += 25) {
      const Rect core{tx, ty, std::min<i64>(25, w - tx), std::min<i64>(20, h - ty)};
      Image<float> window(Rect{core.x - halo, core.y - halo, core.width + 2 * halo, core.height + 2 * halo},
                          std::numeric_limits<float>::quiet_NaN());
      for (i64 y = std::max<i64>(0, window.rect().y); y < std::min(h, window.rect().bottom()); ++y)
        for (i64 x = std::max<i64>(0, window.rect().x); x < std::min(w, window.rect().right()); ++x) window(x, y) = dsm(x, y);
      Image<float> out(core);
      filled_tiles += fill_gaps(window.view(), out.view(), o);
      for (i64 y = core.y; y < core.bottom(); ++y)
        for (i64 x = core.x; x < core.right(); ++x) {
          const float a = out(x, y), b = whole(x, y);
          ASSERT_TRUE((std::isnan(a) && std::isnan(b)) || a == b) << x << ", " << y << ": " << a << " vs " << b;
        }
    }
  EXPECT_EQ(filled_tiles, filled_whole);
}

TEST(Raycast, MissOutsideTheDsm) {
  const Scene s;
  for (const RaycastMethod method : {RaycastMethod::Exact, RaycastMethod::Cached}) {
  SCOPED_TRACE(to_string(method));
  const RayHit miss = s.cast(-50.0, 200.0, 10, nullptr, method);
  EXPECT_EQ(miss.status, RaycastStatus::Miss);
  const UtmProjection other(UtmZone{39, false});
  const Eigen::Vector2d p = s.image_point(50, 50, 10);
  EXPECT_THROW(raycast(s.rpc, s.dsm, other, p.x(), p.y()), InputError);
  }
}

// A town: ground with a gentle slope and bumps, 60 box buildings of 5..40 m
// (some overlapping), a few gap patches, on the Scene's 400 x 400 m grid.
Dsm town(const Scene& s) {
  Dsm d;
  d.zone = s.dsm.zone, d.e0 = s.dsm.e0, d.n0 = s.dsm.n0, d.dx = 1, d.dy = -1;
  d.heights = Image<float>(400, 400);
  for (i64 j = 0; j < 400; ++j)
    for (i64 i = 0; i < 400; ++i)
      d.heights(i, j) = static_cast<float>(10 + 0.01 * i + 0.5 * std::sin(0.1 * i) * std::cos(0.07 * j));
  std::mt19937 rng(17);
  std::uniform_int_distribution<int> pos(10, 370), size(5, 30);
  std::uniform_real_distribution<double> height(5, 40);
  for (int b = 0; b < 60; ++b) {
    const int i0 = pos(rng), j0 = pos(rng), w = size(rng), h = size(rng);
    const float top = static_cast<float>(10 + height(rng));
    for (int j = j0; j < std::min(400, j0 + h); ++j)
      for (int i = i0; i < std::min(400, i0 + w); ++i) d.heights(i, j) = std::max(d.heights(i, j), top);
  }
  for (int g = 0; g < 5; ++g)
    for (int j = 50 + 60 * g; j < 56 + 60 * g; ++j)
      for (int i = 300; i < 304; ++i) d.heights(i, j) = std::numeric_limits<float>::quiet_NaN();
  return d;
}

TEST(Raycast, CachedAndExactAgreeToOneCentimetreOnATown) {
  const Scene s;
  const Dsm d = town(s);
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> u(5, 395);
  std::vector<double> x, y;
  for (int k = 0; k < 1500; ++k) {
    const Eigen::Vector2d p = s.image_point(u(rng), u(rng), 20);
    x.push_back(p.x()), y.push_back(p.y());
  }
  RaycastOptions exact_o, cached_o;
  exact_o.method = RaycastMethod::Exact;
  std::vector<RayHit> exact(x.size()), cached(x.size());
  const RaycastSummary se = raycast_many(s.rpc, d, x, y, exact, exact_o);
  const RaycastSummary sc = raycast_many(s.rpc, d, x, y, cached, cached_o);
  double worst_h = 0, worst_xy = 0;
  int status_differs = 0;
  for (std::size_t k = 0; k < x.size(); ++k) {
    if (exact[k].status != cached[k].status) {
      ++status_differs;
      continue;
    }
    if (!exact[k].ok()) continue;
    worst_h = std::max(worst_h, std::abs(exact[k].h - cached[k].h));
    worst_xy = std::max(worst_xy, std::hypot(exact[k].easting - cached[k].easting, exact[k].northing - cached[k].northing));
  }
  std::printf("town, 1500 rays: exact %lld hits %lld gaps %lld misses; cached %lld hits %lld gaps, %lld exact "
              "fallbacks; status differs %d, worst |dh| %.2e m, worst |dxy| %.2e m\n",
              static_cast<long long>(se.hits), static_cast<long long>(se.gaps), static_cast<long long>(se.misses),
              static_cast<long long>(sc.hits), static_cast<long long>(sc.gaps),
              static_cast<long long>(sc.exact_fallbacks), status_differs, worst_h, worst_xy);
  EXPECT_EQ(se.rays, 1500);
  EXPECT_GT(se.hits, 1300);  // most rays hit; the gaps and the edges make the rest
  EXPECT_GT(se.gaps, 0);
  EXPECT_EQ(status_differs, 0);
  EXPECT_EQ(sc.hits, se.hits);
  EXPECT_LE(worst_h, 0.01);
  EXPECT_LE(worst_xy, 0.01 * kLean + 1e-3);  // horizontal: the height difference along the lean
  EXPECT_LT(sc.exact_fallbacks, 15);         // the cubic stands for this ray everywhere but at edges
  // Batch and single-ray calls agree; the batch does not depend on the thread count.
  for (std::size_t k = 0; k < x.size(); k += 97) {
    const RayHit one = raycast(s.rpc, d, s.utm, x[k], y[k]);
    EXPECT_EQ(one.status, cached[k].status);
    if (one.ok()) {
      EXPECT_NEAR(one.h, cached[k].h, 0.01);
    }
  }
  std::vector<RayHit> serial(x.size());
  tbb::task_arena(1).execute([&] { raycast_many(s.rpc, d, x, y, serial, cached_o); });
  for (std::size_t k = 0; k < x.size(); ++k) {
    EXPECT_EQ(serial[k].status, cached[k].status);
    EXPECT_EQ(serial[k].h, cached[k].h);
  }
  std::vector<RayHit> wrong(3);
  EXPECT_THROW(raycast_many(s.rpc, d, x, y, wrong), InputError);
}

TEST(Raycast, ReadsAUtmGeoTiffDsm) {
  const Scene s;
  const testing::TempDir dir("geometry-dsm");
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
}

// A DSM that is not on a WGS84 UTM grid is refused, and the message names
// the file and what is wrong.
TEST(Raycast, RefusesDsmsOffAWgs84UtmGrid) {
  const testing::TempDir scratch("dsm-crs");
  const auto dir = scratch.path();
  GDALAllRegister();
  auto write = [&](const char* name, int epsg) {
    const auto path = dir / name;
    GDALDatasetH ds = GDALCreate(GDALGetDriverByName("GTiff"), path.c_str(), 8, 8, 1, GDT_Float32, nullptr);
    double gt[6] = {500000, 1, 0, 4000000, 0, -1};
    GDALSetGeoTransform(ds, gt);
    if (epsg) {
      OGRSpatialReferenceH srs = OSRNewSpatialReference(nullptr);
      OSRImportFromEPSG(srs, epsg);
      GDALSetSpatialRef(ds, srs);
      OSRDestroySpatialReference(srs);
    }
    GDALClose(ds);
    return path;
  };
  auto message = [](const std::filesystem::path& p) -> std::string {
    try {
      read_dsm(p);
    } catch (const InputError& e) {
      return e.what();
    }
    return "";
  };
  const std::string geographic = message(write("lonlat.tif", 4326));
  EXPECT_NE(geographic.find("lonlat.tif"), std::string::npos) << geographic;
  EXPECT_NE(geographic.find("not UTM"), std::string::npos) << geographic;
  const std::string nad83 = message(write("nad83.tif", 26917));  // NAD83 / UTM zone 17N
  EXPECT_NE(nad83.find("nad83.tif"), std::string::npos) << nad83;
  EXPECT_NE(nad83.find("not on WGS84"), std::string::npos) << nad83;
  const std::string none = message(write("nocrs.tif", 0));
  EXPECT_NE(none.find("no CRS"), std::string::npos) << none;
  const Dsm ok = read_dsm(write("utm.tif", 32617));
  EXPECT_EQ(ok.zone, (UtmZone{17, true}));
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace tessera::geometry
