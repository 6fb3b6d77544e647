// Box downsampling (downsample.hpp) against a plain loop: random pixels with
// NaN holes and a block with no valid pixel, raster sizes that are not
// multiples of the factor, several factors and tile sizes (the result does
// not depend on the tiling), an integer raster's nodata, and the errors.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <random>

#include "input_error.hpp"
#include "tessera/raster/downsample.hpp"

namespace tessera::raster {
namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

Image<float> plain_box_means(const Image<float>& in, i64 f) {
  const Rect size = downsampled_size(in.rect().width, in.rect().height, f);
  Image<float> out(size.width, size.height);
  for (i64 j = 0; j < size.height; ++j)
    for (i64 i = 0; i < size.width; ++i) {
      double sum = 0;
      i64 n = 0;
      for (i64 y = j * f; y < std::min((j + 1) * f, in.rect().height); ++y)
        for (i64 x = i * f; x < std::min((i + 1) * f, in.rect().width); ++x)
          if (std::isfinite(in(x, y))) sum += in(x, y), ++n;
      out(i, j) = n ? static_cast<float>(sum / double(n)) : kNaN;
    }
  return out;
}

TEST(BoxDownsample, EqualsThePlainLoopForAnyTiling) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> value(-50.0f, 300.0f);
  std::bernoulli_distribution hole(0.1);
  constexpr i64 kW = 203, kH = 157;
  Image<float> fine(kW, kH);
  for (i64 y = 0; y < kH; ++y)
    for (i64 x = 0; x < kW; ++x) fine(x, y) = hole(rng) ? kNaN : value(rng);
  for (i64 y = 40; y < 60; ++y)
    for (i64 x = 80; x < 120; ++x) fine(x, y) = kNaN;  // whole coarse pixels without a valid one
  std::vector<Image<float>> bands;
  bands.push_back(fine.clone());
  const ImageRaster<float> src(std::move(bands));
  for (const i64 f : {1, 2, 4, 7})
    for (const i64 tile : {16, 37, 500}) {
      const Image<float> want = plain_box_means(fine, f);
      ImageRaster<float> out(want.rect().width, want.rect().height, 1);
      StreamOptions so;
      so.tile_width = so.tile_height = tile;
      so.threads = 2;
      box_downsample(src, 0, out, f, so);
      i64 nan = 0;
      for (i64 j = 0; j < want.rect().height; ++j)
        for (i64 i = 0; i < want.rect().width; ++i) {
          const float a = out.band(0)(i, j), b = want(i, j);
          if (std::isnan(b)) {
            ++nan;
            EXPECT_TRUE(std::isnan(a)) << "f " << f << " tile " << tile << " at " << i << ", " << j;
          } else {
            EXPECT_FLOAT_EQ(a, b) << "f " << f << " tile " << tile << " at " << i << ", " << j;
          }
        }
      if (f == 4) {
        EXPECT_GE(nan, 5 * 10) << "the hole block covers whole coarse pixels";
      }
    }
}

TEST(BoxDownsample, LeavesOutAnIntegerRastersNodata) {
  std::vector<Image<std::uint16_t>> bands;
  bands.emplace_back(6, 3);
  Image<std::uint16_t>& b = bands[0];
  // Coarse pixel 0 (x 0..2): 10, 20, nodata, ...; coarse pixel 1 all nodata.
  for (i64 y = 0; y < 3; ++y)
    for (i64 x = 0; x < 6; ++x) b(x, y) = x < 3 ? static_cast<std::uint16_t>(x == 2 ? 0 : 10 * (x + 1)) : 0;
  const ImageRaster<std::uint16_t> src(std::move(bands), 0.0);
  ImageRaster<float> out(2, 1, 1);
  box_downsample(src, 0, out, 3);
  EXPECT_FLOAT_EQ(out.band(0)(0, 0), 15.0f);
  EXPECT_TRUE(std::isnan(out.band(0)(1, 0)));
}

TEST(BoxDownsample, BadInputsAreInputErrors) {
  const ImageRaster<float> src(10, 10, 1);
  ImageRaster<float> out(3, 3, 1), wrong(4, 3, 1);
  EXPECT_NE(testing::input_error([&] { box_downsample(src, 0, out, 0); }).find("factor 0 must lie in 1..64"),
            std::string::npos);
  EXPECT_NE(testing::input_error([&] { box_downsample(src, 1, out, 4); }).find("band 1 out of range"),
            std::string::npos);
  EXPECT_NE(testing::input_error([&] { box_downsample(src, 0, wrong, 4); }).find("must be one f32 band of 3 x 3"),
            std::string::npos);
}

}  // namespace
}  // namespace tessera::raster
