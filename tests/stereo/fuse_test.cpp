// fuse_dsms() / write_fused_dsm() (fuse.hpp): the per-cell median, count and
// NMAD of 200 DSMs at a 32 MiB budget against a direct computation; inputs
// on other grids resampled (exact on planes) and other zones; the same bits
// for every tile size; bad input.
#include "tessera/stereo/fuse.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <random>

#include "temp_dir.hpp"
#include "tessera/core/error.hpp"
#include "tessera/raster/gdal_io.hpp"

namespace tessera::stereo {
namespace {

namespace fs = std::filesystem;
using geometry::DsmGrid;

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

DsmGrid grid_at(double e0, double n0, double cell, i64 w, i64 h, int zone = 17) {
  DsmGrid g;
  g.zone = geometry::UtmZone{zone, true};
  g.e0 = e0, g.n0 = n0, g.dx = cell, g.dy = -cell, g.width = w, g.height = h;
  return g;
}

void write_dsm(const Image<float>& heights, const DsmGrid& grid, const fs::path& path) {
  raster::GeoTiffOptions o;
  o.metadata = grid.metadata();
  o.nodata = std::numeric_limits<double>::quiet_NaN();
  raster::export_geotiff(heights, path, o);
}

double median_of(std::vector<float> v) {
  const std::size_t k = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  if (v.size() % 2) return v[k];
  return 0.5 * (double(*std::max_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k))) + double(v[k]));
}

TEST(Fuse, TwoHundredDsmsAtAThirtyTwoMebibyteBudget) {
  testing::TempDir dir("fuse-200");
  const double cell = 0.5;
  const i64 w = 120, h = 100;
  std::mt19937 rng(7);
  std::normal_distribution<float> noise(0.0f, 0.3f);
  std::vector<fs::path> paths;
  std::vector<Image<float>> images;
  std::vector<std::pair<i64, i64>> offsets;  // input cell (0, 0) in the union's cells
  for (int k = 0; k < 200; ++k) {
    const i64 ox = k % 7, oy = (k / 7) % 5;
    Image<float> img(w, h);
    for (i64 y = 0; y < h; ++y)
      for (i64 x = 0; x < w; ++x) {
        const double gx = double(x + ox), gy = double(y + oy);
        img(x, y) = (x + y + k) % 11 == 0 ? kNaN : static_cast<float>(10 + 0.05 * gx - 0.02 * gy + noise(rng));
      }
    paths.push_back(dir / ("dsm_" + std::to_string(k) + ".tif"));
    write_dsm(img, grid_at(500000.25 + double(ox) * cell, 3350000.25 - double(oy) * cell, cell, w, h), paths.back());
    images.push_back(std::move(img));
    offsets.emplace_back(ox, oy);
  }
  FuseOptions o;
  o.stream.memory_budget = 32LL << 20;
  o.stream.threads = 2;
  const FuseSummary s = write_fused_dsm(paths, dir / "fused.tif", dir / "count.tif", dir / "nmad.tif", o);
  std::printf("%s\n%s\n", s.brief().c_str(), s.stream.brief().c_str());
  EXPECT_EQ(s.inputs, 200);
  EXPECT_EQ(s.resampled_inputs, 0);
  EXPECT_EQ(s.grid.width, w + 6);
  EXPECT_EQ(s.grid.height, h + 4);
  EXPECT_LE(s.stream.accounted_peak, 32LL << 20);
  const Image<float> fused = raster::read_image<float>(dir / "fused.tif");
  const Image<std::uint16_t> count = raster::read_image<std::uint16_t>(dir / "count.tif");
  const Image<float> nmad = raster::read_image<float>(dir / "nmad.tif");
  double worst = 0, worst_nmad = 0;
  for (i64 y = 0; y < s.grid.height; ++y)
    for (i64 x = 0; x < s.grid.width; ++x) {
      std::vector<float> v;
      for (std::size_t k = 0; k < images.size(); ++k) {
        const i64 ix = x - offsets[k].first, iy = y - offsets[k].second;
        if (ix >= 0 && iy >= 0 && ix < w && iy < h && std::isfinite(images[k](ix, iy))) v.push_back(images[k](ix, iy));
      }
      ASSERT_EQ(count(x, y), v.size());
      if (v.empty()) {
        EXPECT_TRUE(std::isnan(fused(x, y)));
        continue;
      }
      const double m = median_of(v);
      worst = std::max(worst, std::abs(fused(x, y) - m));
      std::vector<float> dev;
      for (const float e : v) dev.push_back(std::abs(e - static_cast<float>(m)));
      const double expected_nmad = v.size() > 1 ? 1.4826 * median_of(dev) : 0.0;
      worst_nmad = std::max(worst_nmad, std::abs(nmad(x, y) - expected_nmad));
    }
  EXPECT_LT(worst, 1e-6);
  EXPECT_LT(worst_nmad, 1e-5);
  EXPECT_NEAR(s.median_nmad_m, 0.3, 0.02);  // the inputs' noise

  // Tile size and thread count change nothing.
  FuseOptions small = o;
  small.stream.tile_width = small.stream.tile_height = 37;
  small.stream.threads = 1;
  write_fused_dsm(paths, dir / "fused37.tif", {}, {}, small);
  const Image<float> again = raster::read_image<float>(dir / "fused37.tif");
  EXPECT_EQ(std::memcmp(again.data(), fused.data(), sizeof(float) * static_cast<std::size_t>(fused.rect().area())), 0);
  // A budget below one tile of every input: the engine takes smaller tiles.
  FuseOptions tight = o;
  tight.stream.memory_budget = 3LL << 20;
  const FuseSummary t = write_fused_dsm(paths, dir / "fused_tight.tif", {}, {}, tight);
  std::printf("%s\n", t.stream.brief().c_str());
  EXPECT_FALSE(t.stream.fit.empty());
  EXPECT_LT(t.stream.tile_width, 126);
  EXPECT_LE(t.stream.accounted_peak, 3LL << 20);
  const Image<float> tight_fused = raster::read_image<float>(dir / "fused_tight.tif");
  EXPECT_EQ(std::memcmp(tight_fused.data(), fused.data(), sizeof(float) * static_cast<std::size_t>(fused.rect().area())), 0);
}

TEST(Fuse, OtherGridsAreResampledAndPlanesStayPlanes) {
  testing::TempDir dir("fuse-resample");
  // A plane on a 0.7 m grid, fused onto a 0.5 m grid: bilinear is exact.
  const DsmGrid coarse = grid_at(600000.35, 3400000.35, 0.7, 80, 70);
  Image<float> plane(80, 70);
  auto height = [](double e, double n) { return 20.0 + 0.01 * (e - 600000) - 0.03 * (n - 3400000); };
  for (i64 y = 0; y < 70; ++y)
    for (i64 x = 0; x < 80; ++x) plane(x, y) = static_cast<float>(height(coarse.easting(double(x)), coarse.northing(double(y))));
  write_dsm(plane, coarse, dir / "coarse.tif");
  FuseOptions o;
  o.grid = grid_at(600005.25, 3399995.25, 0.5, 60, 50);
  const FuseSummary s = write_fused_dsm({dir / "coarse.tif"}, dir / "fused.tif", {}, {}, o);
  EXPECT_EQ(s.resampled_inputs, 1);
  const Image<float> fused = raster::read_image<float>(dir / "fused.tif");
  double worst = 0;
  for (i64 y = 0; y < 50; ++y)
    for (i64 x = 0; x < 60; ++x) worst = std::max(worst, std::abs(fused(x, y) - height(o.grid->easting(double(x)), o.grid->northing(double(y)))));
  EXPECT_LT(worst, 1e-4);
  EXPECT_TRUE(geometry::read_dsm_grid(dir / "fused.tif").same_as(*o.grid));

  // Another UTM zone: a constant surface near the zone boundary (-84 deg,
  // 17N's eastern edge seen from 18N) stays constant where it reaches.
  const geometry::UtmProjection z17(geometry::UtmZone{17, true}), z18(geometry::UtmZone{18, true});
  const Eigen::Vector2d in17 = z17.to_grid(-78.001, 30.0), in18 = z18.to_grid(-78.001, 30.0);
  const DsmGrid west = grid_at(in17.x() - 50, in17.y() + 50, 1.0, 100, 100, 17);
  Image<float> flat(100, 100);
  std::fill_n(flat.data(), 100 * 100, 42.5f);
  write_dsm(flat, west, dir / "west.tif");
  FuseOptions cross;
  cross.grid = grid_at(in18.x() - 20, in18.y() + 20, 1.0, 40, 40, 18);
  const FuseSummary c = write_fused_dsm({dir / "west.tif"}, dir / "cross.tif", {}, {}, cross);
  EXPECT_EQ(c.resampled_inputs, 1);
  EXPECT_GT(c.completeness, 0.99);
  const Image<float> crossed = raster::read_image<float>(dir / "cross.tif");
  for (i64 k = 0; k < crossed.rect().area(); ++k) {
    if (std::isfinite(crossed.data()[k])) {
      ASSERT_NEAR(crossed.data()[k], 42.5f, 1e-4);
    }
  }
}

TEST(Fuse, BadInputIsAnInputError) {
  testing::TempDir dir("fuse-bad");
  EXPECT_THROW(write_fused_dsm({}, dir / "x.tif", {}, {}, FuseOptions{}), InputError);
  Image<float> img(10, 10);
  std::fill_n(img.data(), 100, 1.0f);
  raster::export_geotiff(img, dir / "nogeo.tif");
  try {
    write_fused_dsm({dir / "nogeo.tif"}, dir / "x.tif", {}, {}, FuseOptions{});
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("nogeo.tif: the DSM has no geotransform"), std::string::npos) << e.what();
  }
  write_dsm(img, grid_at(500000, 3000000, 1, 10, 10, 17), dir / "a.tif");
  write_dsm(img, grid_at(500000, 3000000, 1, 10, 10, 18), dir / "b.tif");
  EXPECT_THROW(write_fused_dsm({dir / "a.tif", dir / "b.tif"}, dir / "x.tif", {}, {}, FuseOptions{}), InputError);
  EXPECT_FALSE(fs::exists(dir / "x.tif"));
  FuseOptions o;
  o.min_count = 0;
  EXPECT_THROW(o.validate(), InputError);
}

}  // namespace
}  // namespace tessera::stereo
