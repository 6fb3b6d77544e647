// LAS point clouds (las.hpp): files written here by the test's own writer
// (LAS 1.2 format 1 with GeoTIFF keys, LAS 1.4 format 6 with an OGC WKT),
// rasterized by the highest point per cell with noise classes and withheld
// points left out, points on another UTM zone, and the errors: LAZ, not LAS,
// no CRS, truncated.
#include "tessera/stereo/las.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <vector>

#include "las_writer.hpp"
#include "temp_dir.hpp"
#include "tessera/core/error.hpp"
#include "tessera/geometry/crs.hpp"
#include "tessera/raster/crs.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "tessera/stereo/align.hpp"

namespace tessera::stereo {
namespace {

namespace fs = std::filesystem;

using testing::TestPoint;
using testing::write_las;

geometry::DsmGrid test_grid(int zone = 17) {
  geometry::DsmGrid g;
  g.zone = geometry::UtmZone{zone, true};
  g.e0 = 500000.5, g.n0 = 3300019.5, g.dx = 1, g.dy = -1, g.width = 20, g.height = 20;
  return g;
}

// Per cell (i, j) of test_grid(): three ground points, the highest at
// 10 + i + 0.1 j; above it a noise point (class 7) and a withheld point.
std::vector<TestPoint> test_points() {
  std::vector<TestPoint> p;
  for (int j = 0; j < 20; ++j)
    for (int i = 0; i < 20; ++i) {
      const double e = 500000.5 + i, n = 3300019.5 - j, top = 10 + i + 0.1 * j;
      p.push_back({e - 0.3, n + 0.2, top - 1.5});
      p.push_back({e + 0.2, n - 0.3, top});
      p.push_back({e, n, top - 0.7});
      p.push_back({e + 0.1, n + 0.1, top + 30, 7});
      p.push_back({e - 0.1, n - 0.1, top + 20, 2, true});
    }
  p.push_back({400000, 3300000, 5});  // outside the grid
  return p;
}

Image<float> rasterized(const fs::path& path, const geometry::DsmGrid& grid, LasRasterSummary* s = nullptr,
                        i64 band_rows = 7) {
  ChipInfo info;
  info.width = grid.width;
  info.height = grid.height;
  info.type = PixelType::F32;
  auto chip = ChipFile::create(path.string() + ".chip", info);
  LasRasterOptions o;
  o.stream.tile_height = band_rows;
  o.stream.threads = 2;
  const LasRasterSummary r = rasterize_las(path, grid, *chip, o);
  if (s) *s = r;
  Image<float> img(grid.width, grid.height);
  chip->read(0, grid.extent(), AnyView::of(img.view()));
  return img;
}

TEST(Las, HighestPointPerCellWithoutNoiseOrWithheld) {
  testing::TempDir dir("las");
  write_las(dir / "a12.las", test_points(), false, 32617, "");
  write_las(dir / "a14.las", test_points(), true, 0, raster::utm_zone_wkt(17, true));
  for (const char* name : {"a12.las", "a14.las"}) {
    const LasHeader h = read_las_header(dir / name);
    EXPECT_EQ(h.points, 20u * 20u * 5u + 1u) << name;
    EXPECT_EQ(h.zone.number, 17);
    LasRasterSummary s;
    const Image<float> img = rasterized(dir / name, test_grid(), &s);
    for (i64 j = 0; j < 20; ++j)
      for (i64 i = 0; i < 20; ++i) ASSERT_NEAR(img(i, j), 10 + double(i) + 0.1 * double(j), 1e-3) << name << " " << i << "," << j;
    EXPECT_EQ(s.used, 1200u);
    EXPECT_EQ(s.excluded_class, 400u);
    EXPECT_EQ(s.withheld, 400u);
    EXPECT_EQ(s.outside, 1u);
    EXPECT_EQ(s.valid_cells, 400);
  }
  // Bands of any height give the same raster.
  const Image<float> a = rasterized(dir / "a14.las", test_grid(), nullptr, 3), b = rasterized(dir / "a14.las", test_grid(), nullptr, 500);
  EXPECT_EQ(std::memcmp(a.data(), b.data(), 400 * sizeof(float)), 0);
}

TEST(Las, PointsOnAnotherZoneAreTakenThroughLonLat) {
  testing::TempDir dir("las-zone");
  // The same points written in zone 16's coordinates.
  const geometry::UtmProjection z17(geometry::UtmZone{17, true}), z16(geometry::UtmZone{16, true});
  std::vector<TestPoint> p = test_points();
  p.pop_back();
  for (TestPoint& t : p) {
    const Eigen::Vector2d ll = z17.to_geodetic(t.e, t.n);
    const Eigen::Vector2d en = z16.to_grid(ll.x(), ll.y());
    t.e = en.x(), t.n = en.y();
  }
  write_las(dir / "z16.las", p, true, 0, raster::utm_zone_wkt(16, true));
  const Image<float> img = rasterized(dir / "z16.las", test_grid());
  i64 matched = 0;
  for (i64 j = 0; j < 20; ++j)
    for (i64 i = 0; i < 20; ++i) matched += std::abs(img(i, j) - (10 + double(i) + 0.1 * double(j))) < 1e-3;
  EXPECT_EQ(matched, 400);
}

TEST(Las, ErrorsNameTheFileAndWhatIsWrong) {
  testing::TempDir dir("las-bad");
  auto message = [](const fs::path& p) {
    try {
      read_las_header(p);
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  write_las(dir / "c.laz", test_points(), true, 0, raster::utm_zone_wkt(17, true), 0x80);
  const std::string laz = message(dir / "c.laz");
  EXPECT_NE(laz.find("LAZ"), std::string::npos) << laz;
  EXPECT_NE(laz.find("Debian ships no LAZ decoder"), std::string::npos) << laz;
  EXPECT_NE(laz.find("laszip -i"), std::string::npos) << laz;
  std::ofstream(dir / "not.las") << std::string(400, 'x');
  EXPECT_NE(message(dir / "not.las").find("not a LAS file"), std::string::npos);
  write_las(dir / "nocrs.las", test_points(), false, 0, "", 0, false);
  EXPECT_NE(message(dir / "nocrs.las").find("has no CRS"), std::string::npos);
  write_las(dir / "short.las", test_points(), false, 32617, "");
  fs::resize_file(dir / "short.las", fs::file_size(dir / "short.las") - 100);
  EXPECT_NE(message(dir / "short.las").find("more than the file's"), std::string::npos);
  write_las(dir / "geo.las", test_points(), false, 4326, "");
  EXPECT_NE(message(dir / "geo.las").find("is not UTM"), std::string::npos) << message(dir / "geo.las");
}

TEST(Las, AlignTakesAPointCloudAsTheLidar) {
  // Rolling terrain as the "fused" DSM (0.5 m cells), and a point cloud of
  // the same surface moved by (0.7, -0.4, 0.3) m, 16 points per cell (flat
  // roofs alone would not fix a sub-cell shift: the highest point of a cell
  // of a plateau is the plateau wherever the cell lies).
  testing::TempDir dir("las-align");
  auto surface = [](double e, double n) {
    const double u = e - 500000, v = n - 3300000;
    return 5 + 3 * std::sin(u / 7) * std::cos(v / 9) + 2 * std::sin(v / 5 + u / 11);
  };
  geometry::DsmGrid grid;
  grid.zone = geometry::UtmZone{17, true};
  grid.e0 = 500000.25, grid.n0 = 3300099.75, grid.dx = 0.5, grid.dy = -0.5, grid.width = 200, grid.height = 200;
  Image<float> fused(200, 200);
  for (i64 j = 0; j < 200; ++j)
    for (i64 i = 0; i < 200; ++i) fused(i, j) = static_cast<float>(surface(grid.easting(double(i)), grid.northing(double(j))));
  raster::GeoTiffOptions tiff;
  tiff.metadata = grid.metadata();
  raster::export_geotiff(fused, dir / "fused.tif", tiff);
  const double dx = 0.7, dy = -0.4, dz = 0.3;
  std::vector<TestPoint> points;
  for (double n = 3300000.0625; n < 3300100; n += 0.125)
    for (double e = 500000.0625; e < 500100; e += 0.125) points.push_back({e + dx, n + dy, surface(e, n) + dz});
  write_las(dir / "lidar.las", points, true, 0, raster::utm_zone_wkt(17, true));
  AlignOptions o;
  o.max_shift_m = 3;
  const AlignSummary s = write_aligned_lidar(dir / "lidar.las", dir / "fused.tif", dir / "aligned.tif", o);
  std::printf("%s\n", s.brief().c_str());
  // To a fifth of a cell horizontally; dz is high by the highest-point
  // rasterization's own bias on slopes (the top of each cell, measured 0.09 m).
  EXPECT_NEAR(s.dx, dx, 0.1);
  EXPECT_NEAR(s.dy, dy, 0.1);
  EXPECT_GT(s.dz, dz);
  EXPECT_LT(s.dz, dz + 0.15);
  EXPECT_GT(s.after.within_1m, 0.95);
  EXPECT_TRUE(fs::exists(dir / "aligned.tif"));
}

}  // namespace
}  // namespace tessera::stereo
