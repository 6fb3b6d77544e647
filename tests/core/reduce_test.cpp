// Streamed reductions against plain loops: the value range, histograms and
// exact percentiles of rasters holding NaN, +-inf and nodata, over tiles
// small enough that every result is combined from many tile summaries.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "tessera/core/reduce.hpp"

namespace tessera {
namespace {

constexpr i64 kW = 211, kH = 157;

StreamOptions small_tiles(int threads) {
  StreamOptions o;
  o.tile_width = 40;
  o.tile_height = 30;
  o.threads = threads;
  return o;
}

// Floats with a sprinkle of NaN and +-inf, and repeated values.
ImageRaster<float> floats(std::uint64_t seed) {
  ImageRaster<float> r(kW, kH, 2);
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> g(100.f, 40.f);
  for (int b = 0; b < 2; ++b)
    for (i64 y = 0; y < kH; ++y)
      for (i64 x = 0; x < kW; ++x) {
        const auto u = rng() % 100;
        float v = u < 5 ? NAN : u == 5 ? INFINITY : u == 6 ? -INFINITY : u < 20 ? 7.25f : g(rng);
        r.band(b)(x, y) = b == 0 ? v : -v;
      }
  return r;
}

ImageRaster<std::uint16_t> u16_with_nodata(std::uint64_t seed) {
  std::vector<Image<std::uint16_t>> bands;
  bands.emplace_back(kW, kH);
  std::mt19937_64 rng(seed);
  for (i64 y = 0; y < kH; ++y)
    for (i64 x = 0; x < kW; ++x) bands[0](x, y) = static_cast<std::uint16_t>(rng() % 10 == 0 ? 65535 : rng() % 2048);
  return ImageRaster<std::uint16_t>(std::move(bands), 65535.0);
}

template <class T>
std::vector<double> valid_sorted(const ImageRaster<T>& r, int band, std::optional<double> nodata) {
  std::vector<double> v;
  for (i64 y = 0; y < kH; ++y)
    for (i64 x = 0; x < kW; ++x) {
      const double d = static_cast<double>(r.band(band)(x, y));
      if (std::isfinite(d) && !(nodata && d == *nodata)) v.push_back(d);
    }
  std::sort(v.begin(), v.end());
  return v;
}

double nearest_rank(const std::vector<double>& sorted, double q) {
  return sorted[static_cast<std::size_t>(std::floor(q * double(sorted.size() - 1) + 0.5))];
}

TEST(Reduce, RangeEqualsAPlainLoop) {
  const auto r = floats(3);
  for (int band : {0, 1})
    for (int threads : {1, 2}) {
      const std::vector<double> v = valid_sorted(r, band, std::nullopt);
      const ValueRange got = raster_range(r, band, small_tiles(threads));
      EXPECT_EQ(got.count, static_cast<i64>(v.size()));
      EXPECT_EQ(got.invalid, kW * kH - static_cast<i64>(v.size()));
      EXPECT_EQ(got.min, v.front());
      EXPECT_EQ(got.max, v.back());
    }
  const auto u = u16_with_nodata(5);
  const std::vector<double> v = valid_sorted(u, 0, 65535.0);
  const ValueRange got = raster_range(u, 0, small_tiles(2));
  EXPECT_EQ(got.count, static_cast<i64>(v.size()));
  EXPECT_EQ(got.max, v.back()) << "nodata 65535 must not count";
  // value_range on a view is the same scan.
  const ValueRange in_memory = value_range(u.band(0).cview(), 65535.0);
  EXPECT_EQ(in_memory.count, got.count);
  EXPECT_EQ(in_memory.min, got.min);
}

TEST(Reduce, HistogramEqualsAPlainLoop) {
  const auto r = floats(4);
  const Histogram h = raster_histogram(r, 0, 0.0, 200.0, 20, small_tiles(2));
  std::vector<i64> bins(20, 0);
  i64 below = 0, above = 0, invalid = 0;
  for (i64 y = 0; y < kH; ++y)
    for (i64 x = 0; x < kW; ++x) {
      const double v = r.band(0)(x, y);
      if (!std::isfinite(v)) ++invalid;
      else if (v < 0) ++below;
      else if (v > 200) ++above;
      else ++bins[static_cast<std::size_t>(std::min<i64>(19, static_cast<i64>(v / 10.0)))];
    }
  EXPECT_EQ(h.bins, bins);
  EXPECT_EQ(h.below, below);
  EXPECT_EQ(h.above, above);
  EXPECT_EQ(h.invalid, invalid);
  EXPECT_THROW(raster_histogram(r, 0, 1.0, 1.0, 10), InputError);
  EXPECT_THROW(raster_histogram(r, 0, 0.0, 1.0, 0), InputError);
}

TEST(Reduce, PercentilesAreExact) {
  const std::vector<double> qs{0.0, 0.02, 0.25, 0.5, 0.5, 0.98, 1.0};
  const auto r = floats(6);
  for (int band : {0, 1}) {
    const std::vector<double> v = valid_sorted(r, band, std::nullopt);
    const std::vector<double> got = raster_percentiles(r, band, qs, small_tiles(2));
    for (std::size_t i = 0; i < qs.size(); ++i) EXPECT_EQ(got[i], nearest_rank(v, qs[i])) << "q " << qs[i];
  }
  const auto u = u16_with_nodata(7);
  const std::vector<double> v = valid_sorted(u, 0, 65535.0);
  const std::vector<double> got = raster_percentiles(u, 0, qs, small_tiles(1));
  for (std::size_t i = 0; i < qs.size(); ++i) EXPECT_EQ(got[i], nearest_rank(v, qs[i])) << "q " << qs[i];
  // Doubles need all four 16-bit digits.
  ImageRaster<double> d(kW, kH, 1);
  std::mt19937_64 rng(8);
  std::uniform_real_distribution<double> un(-1e6, 1e6);
  for (i64 y = 0; y < kH; ++y)
    for (i64 x = 0; x < kW; ++x) d.band(0)(x, y) = x % 17 == 0 ? NAN : un(rng);
  const std::vector<double> dv = valid_sorted(d, 0, std::nullopt);
  const std::vector<double> dg = raster_percentiles(d, 0, qs, small_tiles(2));
  for (std::size_t i = 0; i < qs.size(); ++i) EXPECT_EQ(dg[i], nearest_rank(dv, qs[i])) << "q " << qs[i];
  EXPECT_THROW(raster_percentiles(d, 0, {1.5}), InputError);
}

TEST(Reduce, EmptyBandsAndBadBands) {
  ImageRaster<float> nan(50, 50, 1, NAN);
  const ValueRange r = raster_range(nan, 0);
  EXPECT_TRUE(r.empty());
  EXPECT_EQ(r.invalid, 2500);
  EXPECT_TRUE(std::isnan(raster_percentiles(nan, 0, {0.5})[0]));
  EXPECT_THROW(raster_range(nan, 1), InputError);
}

}  // namespace
}  // namespace tessera
