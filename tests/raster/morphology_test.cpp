// Min and max filters against the brute-force window: random heights with NaN
// holes, radii 0 to 40 (wider than the raster too), an output rect inside the
// input's, windows without a valid cell, and the errors.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include "tessera/raster/morphology.hpp"
#include "input_error.hpp"

namespace tessera::raster {
namespace {

float brute(const Image<float>& in, i64 x, i64 y, i64 r, bool is_max) {
  float best = std::numeric_limits<float>::quiet_NaN();
  for (i64 v = std::max(in.rect().y, y - r); v < std::min(in.rect().bottom(), y + r + 1); ++v)
    for (i64 u = std::max(in.rect().x, x - r); u < std::min(in.rect().right(), x + r + 1); ++u) {
      const float h = in(u, v);
      if (std::isnan(h)) continue;
      if (std::isnan(best) || (is_max ? h > best : h < best)) best = h;
    }
  return best;
}

TEST(Morphology, MatchesTheBruteForceWindow) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> height(-20.0f, 80.0f);
  std::bernoulli_distribution hole(0.15);
  Image<float> in(Rect{-5, 3, 61, 37});
  for (i64 y = in.rect().y; y < in.rect().bottom(); ++y)
    for (i64 x = in.rect().x; x < in.rect().right(); ++x)
      in(x, y) = hole(rng) ? std::numeric_limits<float>::quiet_NaN() : height(rng);
  // A block of holes wider than small windows: NaN where no valid cell.
  for (i64 y = 10; y < 20; ++y)
    for (i64 x = 10; x < 25; ++x) in(x, y) = std::numeric_limits<float>::quiet_NaN();
  for (const i64 r : {0, 1, 2, 3, 7, 16, 40})
    for (const Rect out_rect : {in.rect(), Rect{2, 8, 30, 20}})
      for (const bool is_max : {false, true}) {
        Image<float> out(out_rect);
        (is_max ? max_filter : min_filter)(in.view(), out.view(), r);
        i64 nans = 0;
        for (i64 y = out_rect.y; y < out_rect.bottom(); ++y)
          for (i64 x = out_rect.x; x < out_rect.right(); ++x) {
            const float want = brute(in, x, y, r, is_max);
            if (std::isnan(want)) {
              ++nans;
              EXPECT_TRUE(std::isnan(out(x, y))) << "r " << r << " at " << x << "," << y;
            } else {
              EXPECT_EQ(out(x, y), want) << "r " << r << " max " << is_max << " at " << x << "," << y;
            }
          }
        if (r == 1 && out_rect == in.rect()) {
          EXPECT_GT(nans, 0);  // the hole block's interior
        }
      }
}

TEST(Morphology, BadArgumentsAreInputErrors) {
  Image<float> in(10, 10, 1.0f), out(Rect{5, 5, 10, 10});
  EXPECT_NE(testing::input_error([&] { min_filter(in.view(), out.view(), 1); }).find("not inside"), std::string::npos);
  Image<float> same(10, 10);
  EXPECT_NE(testing::input_error([&] { max_filter(in.view(), same.view(), -1); }).find("radius"), std::string::npos);
}

}  // namespace
}  // namespace tessera::raster
