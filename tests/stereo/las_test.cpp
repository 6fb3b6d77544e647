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

#include "temp_dir.hpp"
#include "tessera/core/error.hpp"
#include "tessera/geometry/crs.hpp"
#include "tessera/raster/crs.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "tessera/stereo/align.hpp"

namespace tessera::stereo {
namespace {

namespace fs = std::filesystem;

struct TestPoint {
  double e, n, z;
  int cls = 2;
  bool withheld = false;
};

template <class T>
void put(std::vector<unsigned char>& b, std::size_t at, T v) {
  if (b.size() < at + sizeof v) b.resize(at + sizeof v, 0);
  std::memcpy(b.data() + at, &v, sizeof v);
}

// A LAS file by the specification's byte offsets: 1.2 format 1 with a
// GeoKeyDirectory (EPSG code), or 1.4 format 6 with an OGC WKT record.
void write_las(const fs::path& path, const std::vector<TestPoint>& points, bool v14, int epsg, const std::string& wkt,
               int format_byte_flags = 0, bool with_crs = true) {
  const std::uint16_t header_size = v14 ? 375 : 227;
  const int format = v14 ? 6 : 1;
  const std::uint16_t record = v14 ? 30 : 28;
  std::vector<unsigned char> vlr;
  if (with_crs) {
    std::vector<unsigned char> data;
    std::uint16_t id = 0;
    if (v14) {
      data.assign(wkt.begin(), wkt.end());
      data.push_back(0);
      id = 2112;
    } else {
      for (const std::uint16_t k : {1, 1, 0, 1, 3072, 0, 1, static_cast<int>(epsg)}) put(data, data.size(), k);
      id = 34735;
    }
    vlr.assign(54, 0);
    std::memcpy(vlr.data() + 2, "LASF_Projection", 15);
    put<std::uint16_t>(vlr, 18, id);
    put<std::uint16_t>(vlr, 20, static_cast<std::uint16_t>(data.size()));
    vlr.insert(vlr.end(), data.begin(), data.end());
  }
  std::vector<unsigned char> h(header_size, 0);
  std::memcpy(h.data(), "LASF", 4);
  h[24] = 1;
  h[25] = v14 ? 4 : 2;
  put<std::uint16_t>(h, 94, header_size);
  put<std::uint32_t>(h, 96, static_cast<std::uint32_t>(header_size + vlr.size()));
  put<std::uint32_t>(h, 100, with_crs ? 1 : 0);
  h[104] = static_cast<unsigned char>(format | format_byte_flags);
  put<std::uint16_t>(h, 105, record);
  put<std::uint32_t>(h, 107, v14 ? 0 : static_cast<std::uint32_t>(points.size()));
  const double scale = 0.001, oe = 500000, on = 3300000, oz = 0;
  for (int k = 0; k < 3; ++k) put<double>(h, 131 + 8 * k, scale);
  put<double>(h, 155, oe);
  put<double>(h, 163, on);
  put<double>(h, 171, oz);
  if (v14) put<std::uint64_t>(h, 247, points.size());
  std::vector<unsigned char> body;
  for (const TestPoint& p : points) {
    std::vector<unsigned char> r(record, 0);
    put<std::int32_t>(r, 0, static_cast<std::int32_t>(std::lround((p.e - oe) / scale)));
    put<std::int32_t>(r, 4, static_cast<std::int32_t>(std::lround((p.n - on) / scale)));
    put<std::int32_t>(r, 8, static_cast<std::int32_t>(std::lround((p.z - oz) / scale)));
    if (v14) {
      r[14] = 0x11;  // return 1 of 1
      r[15] = p.withheld ? 0x04 : 0;
      r[16] = static_cast<unsigned char>(p.cls);
    } else {
      r[14] = 0x09;
      r[15] = static_cast<unsigned char>((p.cls & 0x1F) | (p.withheld ? 0x80 : 0));
    }
    body.insert(body.end(), r.begin(), r.end());
  }
  std::ofstream out(path, std::ios::binary);
  out.write(reinterpret_cast<const char*>(h.data()), static_cast<std::streamsize>(h.size()));
  out.write(reinterpret_cast<const char*>(vlr.data()), static_cast<std::streamsize>(vlr.size()));
  out.write(reinterpret_cast<const char*>(body.data()), static_cast<std::streamsize>(body.size()));
}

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
