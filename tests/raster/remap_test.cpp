// The remap kernel against a naive per-pixel reference (double precision,
// textbook formulas), tile and thread invariance, nodata, identity maps,
// far-away source windows, bent maps, and input errors.
#include "tessera/raster/remap.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <atomic>
#include <chrono>
#include <functional>
#include <thread>
#include <iostream>
#include <limits>
#include <random>

#include "tessera/core/error.hpp"
#include "tessera/core/chip_file.hpp"
#include "tessera/core/raster_source.hpp"
#include "tessera/core/units.hpp"
#include "temp_dir.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "test_data.hpp"

#include <filesystem>
#include <unistd.h>

using namespace tessera;
using namespace tessera::raster;

namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

// A smooth random texture in [0, 100] with a few NaN holes.
Image<float> texture(i64 w, i64 h, std::uint32_t seed, int holes = 0) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const double p1 = u(rng) * 6.28, p2 = u(rng) * 6.28;
  Image<float> img(w, h);
  for (i64 y = 0; y < h; ++y)
    for (i64 x = 0; x < w; ++x)
      img(x, y) = static_cast<float>(50 + 25 * std::sin(0.071 * x + p1) * std::cos(0.053 * y + p2) + 24 * u(rng));
  for (int k = 0; k < holes; ++k) {
    const i64 cx = static_cast<i64>(u(rng) * w), cy = static_cast<i64>(u(rng) * h);
    for (i64 y = std::max<i64>(0, cy - 2); y < std::min(h, cy + 3); ++y)
      for (i64 x = std::max<i64>(0, cx - 2); x < std::min(w, cx + 3); ++x) img(x, y) = kNaN;
  }
  return img;
}

// x/y maps for an output of w x h: rotation by `angle` and shear about the
// output centre, then a translation, plus an optional bend (sinusoid).
std::vector<Image<float>> affine_map(i64 w, i64 h, double angle, double shear, double tx, double ty,
                                     double bend = 0, int nan_every = 0) {
  std::vector<Image<float>> m;
  m.emplace_back(w, h);
  m.emplace_back(w, h);
  const double c = std::cos(angle), s = std::sin(angle), cx = w / 2.0, cy = h / 2.0;
  i64 k = 0;
  for (i64 y = 0; y < h; ++y)
    for (i64 x = 0; x < w; ++x, ++k) {
      const double dx = x - cx, dy = y - cy;
      const double sx = c * (dx + shear * dy) - s * dy + cx + tx + bend * std::sin(y * 0.01);
      const double sy = s * (dx + shear * dy) + c * dy + cy + ty + bend * std::cos(x * 0.013);
      m[0](x, y) = static_cast<float>(sx);
      m[1](x, y) = static_cast<float>(sy);
      if (nan_every > 0 && k % nan_every == 0) m[0](x, y) = kNaN;
    }
  return m;
}

double keys(double t, double a) {
  t = std::abs(t);
  if (t <= 1) return (a + 2) * t * t * t - (a + 3) * t * t + 1;
  if (t < 2) return a * t * t * t - 5 * a * t * t + 8 * a * t - 4 * a;
  return 0;
}

// The textbook definition, one pixel at a time.
double naive_sample(const Image<float>& src, std::optional<double> nodata, double x, double y, Interpolation interp,
                    double a) {
  if (!std::isfinite(x) || !std::isfinite(y)) return NAN;
  const double fx0 = std::floor(x), fy0 = std::floor(y);
  const int lo = interp == Interpolation::Bilinear ? 0 : -1, hi = interp == Interpolation::Bilinear ? 1 : 2;
  double acc = 0;
  for (int j = lo; j <= hi; ++j)
    for (int i = lo; i <= hi; ++i) {
      const double px = fx0 + i, py = fy0 + j;
      const double wx = interp == Interpolation::Bilinear ? 1 - std::abs(x - px) : keys(x - px, a);
      const double wy = interp == Interpolation::Bilinear ? 1 - std::abs(y - py) : keys(y - py, a);
      if (wx == 0 || wy == 0) continue;
      if (px < 0 || py < 0 || px >= src.width() || py >= src.height()) return NAN;
      const double v = src(static_cast<i64>(px), static_cast<i64>(py));
      if (std::isnan(v) || (nodata && v == *nodata)) return NAN;
      acc += wx * wy * v;
    }
  return acc;
}

struct Comparison {
  double max_diff = 0;
  i64 nan_mismatch = 0, valid = 0;
};

Comparison compare_to_naive(const Image<float>& out, const Image<float>& src, std::optional<double> nodata,
                            const std::vector<Image<float>>& map, Interpolation interp, double a) {
  Comparison c;
  for (i64 y = 0; y < out.height(); ++y)
    for (i64 x = 0; x < out.width(); ++x) {
      const double ref = naive_sample(src, nodata, map[0](x, y), map[1](x, y), interp, a);
      const double got = out(x, y);
      if (std::isnan(ref) != std::isnan(got)) {
        ++c.nan_mismatch;
        continue;
      }
      if (std::isnan(ref)) continue;
      ++c.valid;
      c.max_diff = std::max(c.max_diff, std::abs(ref - got));
    }
  std::printf("  naive comparison (%s): %lld valid, max |diff| %.3g\n", interpolation_name(interp),
              static_cast<long long>(c.valid), c.max_diff);
  return c;
}

Image<float> run_streamed(const RasterSource& src, std::vector<Image<float>> map, const RemapOptions& opt) {
  const i64 w = map[0].width(), h = map[0].height();
  ImageRaster<float> map_raster(std::move(map));
  ImageRaster<float> out(w, h, 1, 0.0f);
  const RemapSummary s = remap(src, map_raster, out, opt);
  EXPECT_EQ(s.output_pixels, w * h);
  return std::move(out.band(0));
}

bool bit_identical(const Image<float>& a, const Image<float>& b) {
  return a.rect() == b.rect() &&
         std::memcmp(a.data(), b.data(), sizeof(float) * static_cast<std::size_t>(a.rect().area())) == 0;
}

}  // namespace

class RemapVsNaive : public ::testing::TestWithParam<Interpolation> {};

TEST_P(RemapVsNaive, RotatedShearedMapWithHolesMatchesReference) {
  const Interpolation interp = GetParam();
  const Image<float> src = texture(420, 380, 11, 25);
  // Partly outside the source (corners), NaN map values every 97th pixel.
  auto map = affine_map(400, 360, 0.5, 0.15, 4.0, -3.0, 0.0, 97);
  std::vector<Image<float>> bands;
  bands.push_back(src.clone());
  ImageRaster<float> source(std::move(bands));
  RemapOptions opt;
  opt.interpolation = interp;
  opt.stream.tile_width = 128;
  opt.stream.tile_height = 96;
  opt.stream.threads = 2;
  const Image<float> out = run_streamed(source, [&] {
    std::vector<Image<float>> m;
    m.push_back(map[0].clone());
    m.push_back(map[1].clone());
    return m;
  }(), opt);
  const Comparison c = compare_to_naive(out, src, std::nullopt, map, interp, -0.5);
  EXPECT_EQ(c.nan_mismatch, 0);
  // Both the valid and the invalid parts are substantial.
  EXPECT_GT(c.valid, 400 * 360 / 2);
  EXPECT_LT(c.valid, 400 * 360 * 95 / 100);
  // Measured: 1.4e-5 (bilinear), 3.0e-5 (bicubic) on values of 0..100.
  EXPECT_LE(c.max_diff, 1e-4);
}

TEST_P(RemapVsNaive, IdentityMapReproducesEveryPixel) {
  const Interpolation interp = GetParam();
  const Image<float> src = texture(130, 70, 5);
  auto map = affine_map(130, 70, 0.0, 0.0, 0.0, 0.0);
  Image<float> out(130, 70);
  remap_tile(src.cview(), std::nullopt, map[0].cview(), map[1].cview(), out.view(), interp);
  EXPECT_TRUE(bit_identical(out, src));
}

TEST_P(RemapVsNaive, BentMapAndFarSourceWindow) {
  const Interpolation interp = GetParam();
  // The output (300 x 200) reads from around x = 2500 of a 3000-wide source.
  const Image<float> src = texture(3000, 400, 3);
  auto map = affine_map(300, 200, -0.3, -0.1, 2500.0, 80.0, 6.0);
  std::vector<Image<float>> bands;
  bands.push_back(src.clone());
  ImageRaster<float> source(std::move(bands));
  RemapOptions opt;
  opt.interpolation = interp;
  opt.stream.tile_width = 64;
  opt.stream.tile_height = 64;
  std::vector<Image<float>> m;
  m.push_back(map[0].clone());
  m.push_back(map[1].clone());
  const Image<float> out = run_streamed(source, std::move(m), opt);
  const Comparison c = compare_to_naive(out, src, std::nullopt, map, interp, -0.5);
  EXPECT_EQ(c.nan_mismatch, 0);
  EXPECT_EQ(c.valid, 300 * 200);
  EXPECT_LE(c.max_diff, 1e-4);
}

INSTANTIATE_TEST_SUITE_P(Interpolations, RemapVsNaive,
                         ::testing::Values(Interpolation::Bilinear, Interpolation::Bicubic),
                         [](const auto& info) { return std::string(interpolation_name(info.param)); });

TEST(Remap, IntegerNodataSourceIsConvertedAndMasked) {
  // A u16 source with nodata 0: taps touching a 0 give NaN.
  Image<std::uint16_t> src16(200, 150);
  const Image<float> tex = texture(200, 150, 9);
  Image<float> as_float(200, 150);
  for (i64 y = 0; y < 150; ++y)
    for (i64 x = 0; x < 200; ++x) {
      const bool hole = (x / 10 + y / 7) % 13 == 0;
      src16(x, y) = hole ? 0 : static_cast<std::uint16_t>(1 + 300 * tex(x, y));
      as_float(x, y) = src16(x, y);
    }
  std::vector<Image<std::uint16_t>> bands;
  bands.push_back(std::move(src16));
  ImageRaster<std::uint16_t> source(std::move(bands), 0.0);
  auto map = affine_map(180, 140, 0.2, 0.0, 1.0, 2.0);
  for (Interpolation interp : {Interpolation::Bilinear, Interpolation::Bicubic}) {
    RemapOptions opt;
    opt.interpolation = interp;
    opt.stream.tile_width = 50;
    opt.stream.tile_height = 40;
    std::vector<Image<float>> m;
    m.push_back(map[0].clone());
    m.push_back(map[1].clone());
    const Image<float> out = run_streamed(source, std::move(m), opt);
    const Comparison c = compare_to_naive(out, as_float, 0.0, map, interp, -0.5);
    EXPECT_EQ(c.nan_mismatch, 0) << interpolation_name(interp);
    EXPECT_GT(c.valid, 180 * 140 / 2);
    EXPECT_LT(c.valid, 180 * 140 * 95 / 100);
    // Values up to ~30000, float32 precision: measured 3.4e-3 (bilinear), 6.8e-3 (bicubic).
    EXPECT_LE(c.max_diff, 2e-2) << interpolation_name(interp);
  }
}

TEST(Remap, BitIdenticalAcrossTileSizesAndThreads) {
  const Image<float> src = texture(700, 600, 21, 40);
  auto map = affine_map(650, 560, 0.7, 0.2, 0.0, 0.0, 3.0, 131);
  auto run = [&](Interpolation interp, i64 tw, i64 th, int threads) {
    std::vector<Image<float>> bands;
    bands.push_back(src.clone());
    ImageRaster<float> source(std::move(bands));
    std::vector<Image<float>> m;
    m.push_back(map[0].clone());
    m.push_back(map[1].clone());
    RemapOptions opt;
    opt.interpolation = interp;
    opt.stream.tile_width = tw;
    opt.stream.tile_height = th;
    opt.stream.threads = threads;
    return run_streamed(source, std::move(m), opt);
  };
  for (Interpolation interp : {Interpolation::Bilinear, Interpolation::Bicubic}) {
    const Image<float> whole = run(interp, 650, 560, 1);
    EXPECT_TRUE(bit_identical(whole, run(interp, 500, 500, 2))) << interpolation_name(interp);
    EXPECT_TRUE(bit_identical(whole, run(interp, 97, 61, 2))) << interpolation_name(interp);
    EXPECT_TRUE(bit_identical(whole, run(interp, 33, 250, 1))) << interpolation_name(interp);
    // And equal to the kernel run on the whole image in one call.
    Image<float> direct(650, 560);
    remap_tile(src.cview(), std::nullopt, map[0].cview(), map[1].cview(), direct.view(), interp);
    EXPECT_TRUE(bit_identical(whole, direct)) << interpolation_name(interp);
  }
}

TEST(Remap, NarrowSourceWindowsAtTheBorder) {
  // Every sample on the last column (integer x): the window is 1 pixel wide.
  const Image<float> src = texture(50, 40, 8);
  std::vector<Image<float>> bands;
  bands.push_back(src.clone());
  ImageRaster<float> source(std::move(bands));
  std::vector<Image<float>> map;
  map.emplace_back(3, 40, 49.0f);
  map.emplace_back(3, 40);
  for (i64 y = 0; y < 40; ++y)
    for (i64 x = 0; x < 3; ++x) map[1](x, y) = static_cast<float>(y);
  RemapOptions opt;
  opt.stream.tile_width = 3;
  opt.stream.tile_height = 1;  // a 1 x 1 window per tile
  const Image<float> out = run_streamed(source, std::move(map), opt);
  for (i64 y = 0; y < 40; ++y)
    for (i64 x = 0; x < 3; ++x) ASSERT_EQ(out(x, y), src(49, y));
}

TEST(Remap, MapOutsideTheSourceGivesNan) {
  const Image<float> src = texture(100, 100, 1);
  std::vector<Image<float>> bands;
  bands.push_back(src.clone());
  ImageRaster<float> source(std::move(bands));
  const Image<float> out = run_streamed(source, affine_map(120, 90, 0.0, 0.0, 5000.0, -7000.0), RemapOptions{});
  for (i64 y = 0; y < 90; ++y)
    for (i64 x = 0; x < 120; ++x) ASSERT_TRUE(std::isnan(out(x, y)));
}

TEST(Remap, ClearErrors) {
  std::vector<Image<float>> bands;
  bands.push_back(texture(50, 50, 1));
  ImageRaster<float> source(std::move(bands));
  ImageRaster<float> one_band(40, 40, 1, 0.0f), map(40, 40, 2, 0.0f), out(40, 40, 1, 0.0f), small(30, 40, 1, 0.0f);
  ImageRaster<std::uint16_t> out16(40, 40, 1, 0);
  auto message = [](auto&& f) {
    try {
      f();
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message([&] { remap(source, one_band, out); }).find("2 (x, y)"), std::string::npos);
  EXPECT_NE(message([&] { remap(source, map, small); }).find("must match"), std::string::npos);
  EXPECT_NE(message([&] { remap(source, map, out16); }).find("must be f32"), std::string::npos);
  RemapOptions bad;
  bad.cubic_a = 0.5f;
  EXPECT_NE(message([&] { remap(source, map, out, bad); }).find("cubic_a"), std::string::npos);
  EXPECT_THROW(parse_interpolation("nearest"), InputError);
}

TEST(Remap, StreamsStraightFromAGeoTiff) {
  // The Pleiades crop (u16, GDAL) as the remap source, read window by window
  // through GdalSource from 2 threads, equals the same job on the pixels in memory.
  const std::filesystem::path tif = tessera::testing::pleiades(1);
  const auto gdal = GdalSource::open(tif);
  std::vector<Image<float>> bands;
  bands.push_back(read_image<float>(tif));
  const ImageRaster<float> memory(std::move(bands));
  auto map = affine_map(600, 500, 0.35, 0.1, 200.0, 250.0, 2.0);
  auto copy = [&] {
    std::vector<Image<float>> m;
    m.push_back(map[0].clone());
    m.push_back(map[1].clone());
    return m;
  };
  RemapOptions opt;
  opt.interpolation = Interpolation::Bicubic;
  opt.stream.tile_width = 128;
  opt.stream.tile_height = 128;
  opt.stream.threads = 2;
  const Image<float> from_file = run_streamed(*gdal, copy(), opt);
  const Image<float> from_memory = run_streamed(memory, copy(), opt);
  EXPECT_TRUE(bit_identical(from_file, from_memory));
  i64 valid = 0;
  for (i64 y = 0; y < 500; ++y)
    for (i64 x = 0; x < 600; ++x) valid += !std::isnan(from_file(x, y));
  EXPECT_EQ(valid, 600 * 500);  // the map stays inside the 1024 x 1024 crop
}

namespace tessera::raster {
namespace {

std::int64_t peak_rss_bytes() {
  std::ifstream status("/proc/self/status");
  std::string key;
  while (status >> key) {
    if (key == "VmHWM:") {
      std::int64_t kib = 0;
      status >> kib;
      return kib * 1024;
    }
    std::getline(status, key);
  }
  return -1;
}

// A raster computed on demand: the pixels of a function of (x, y), any size,
// no memory beyond the window asked for. Reads of `slow` after the first
// `fast_reads` take half a second (a slow disk, for the budget's sake).
class FunctionRaster final : public RasterSource {
 public:
  using Fn = std::function<float(int band, i64 x, i64 y)>;
  FunctionRaster(i64 size, int bands, Fn fn, Rect slow = {}, int fast_reads = 0)
      : size_(size), bands_(bands), fn_(std::move(fn)), slow_(slow), fast_reads_(fast_reads) {}
  RasterInfo info() const override { return RasterInfo{size_, size_, bands_, PixelType::F32, std::nullopt}; }
  void read(int band, const Rect& window, const AnyView& dst) const override {
    if (!slow_.empty() && window == slow_ && band == 0 && reads_++ >= fast_reads_)
      std::this_thread::sleep_for(std::chrono::milliseconds(500));
    const View<float> v = dst.as<float>();
    for (i64 y = window.y; y < window.bottom(); ++y)
      for (i64 x = window.x; x < window.right(); ++x) v(x, y) = fn_(band, x, y);
  }
  std::string describe() const override { return "function raster"; }

 private:
  i64 size_;
  int bands_;
  Fn fn_;
  Rect slow_;
  int fast_reads_;
  mutable std::atomic<int> reads_{0};
};

// A kernel with data-dependent windows on a chip far larger than the budget:
// a 20000 x 20000 output (1.6 GB on disk) through a rotated, shifted map,
// with 64 MiB. The windows are planned inside the budget from the map; the
// process's peak resident set (planning included) grows by at most the
// budget plus 64 MiB.
TEST(Remap, HugeChipStreamsWithinBudgetIncludingItsPlanning) {
  testing::TempDir dir("remap-budget");
  constexpr i64 side = 20000;
  const std::int64_t budget = 64 << 20;
  // A slight rotation about the centre plus a shift: every tile's window is
  // its own, displaced from the tile. The first tile's map is slow to read in
  // the main pass (its plan read is the first), so that the later tiles
  // finish and wait for it to be combined first, holding their memory: the
  // budget bounds them, and the test can tell.
  const double c = std::cos(0.01), s = std::sin(0.01), mid = side / 2.0;
  const FunctionRaster map(
      side, 2,
      [=](int band, i64 x, i64 y) {
        const double dx = double(x) - mid, dy = double(y) - mid;
        return static_cast<float>(band == 0 ? mid + c * dx - s * dy + 37.25 : mid + s * dx + c * dy - 11.5);
      },
      Rect{0, 0, 500, 500}, 1);
  const FunctionRaster source(side, 1, [](int, i64 x, i64 y) { return static_cast<float>(0.001 * x + 0.002 * y); });
  const std::int64_t rss_before = peak_rss_bytes();
  ChipInfo info;
  info.width = info.height = side;
  info.type = PixelType::F32;
  auto out = ChipFile::create(dir / "out.chip", info);
  RemapOptions o;
  o.stream.memory_budget = budget;
  o.stream.threads = 2;
  // Let the budget, not the default cap, decide how many tiles are in flight.
  o.stream.max_tiles_in_flight = 1000;
  const RemapSummary r = remap(source, map, *out, o);
  EXPECT_LE(r.stream.accounted_peak, budget);
  EXPECT_GT(r.stream.accounted_peak, budget / 2) << "the budget was not used: the test proves nothing";
  EXPECT_GT(r.stream.plan_bytes, 0);
  EXPECT_EQ(r.stream.tiles, 40 * 40);
  EXPECT_GT(r.largest_window, 500 * 500);
  const std::int64_t rss = peak_rss_bytes();
  EXPECT_LE(rss - rss_before, budget + (64 << 20))
      << "peak RSS " << format_byte_size(rss) << " (before: " << format_byte_size(rss_before) << ")";
  std::cout << "remap 20000^2 under " << format_byte_size(budget) << ": peak RSS " << format_byte_size(rss)
            << ", before " << format_byte_size(rss_before) << "; " << r.brief() << "\n";
  // The linear source is reproduced exactly by bilinear interpolation.
  for (const auto& [x, y] : {std::pair<i64, i64>{5000, 7000}, {123, 19876}, {19999, 1}, {10000, 10000}}) {
    Image<float> px(Rect{x, y, 1, 1});
    out->read<float>(0, px.view());
    Image<float> m(Rect{x, y, 1, 1}), n(Rect{x, y, 1, 1});
    map.read(0, px.rect(), AnyView::of(m.view()));
    map.read(1, px.rect(), AnyView::of(n.view()));
    const double sx = m(x, y), sy = n(x, y);
    if (sx < 0 || sy < 0 || sx > side - 1 || sy > side - 1) {
      EXPECT_TRUE(std::isnan(px(x, y))) << x << "," << y;
    } else {
      EXPECT_NEAR(px(x, y), 0.001 * sx + 0.002 * sy, 1e-3) << x << "," << y;
    }
  }
}

}  // namespace
}  // namespace tessera::raster
