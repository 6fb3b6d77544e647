// Tests of sgm_match(): exact disparities on shifted random textures,
// bit-identical SIMD paths and pixel types, the left-right check on a synthetic occlusion,
// and option validation; then its steps one by one (stereo/match/src/sgm_steps.hpp:
// intensity range, P2 table, right span of a row, speckle filter, right-view
// output; the ISA units' per-row winner-takes-all and checks).
#include "tessera/stereo/sgm.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <random>
#include <string>
#include <utility>
#include <vector>
#include <algorithm>

#include "../../stereo/match/src/sgm_steps.hpp"
#include "tessera/core/arena.hpp"

namespace tessera::stereo {
namespace {

const float kNaN = std::numeric_limits<float>::quiet_NaN();

Image<std::uint8_t> random_texture(i64 w, i64 h, unsigned seed) {
  Image<std::uint8_t> img(w, h);
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> dist(0, 255);
  for (i64 y = 0; y < h; ++y)
    for (i64 x = 0; x < w; ++x) img(x, y) = static_cast<std::uint8_t>(dist(rng));
  return img;
}

// right(x, y) = left(x - shift, y): the left pixel p matches q = p + shift.
template <class T>
Image<T> shifted(const Image<T>& left, int shift, T fill) {
  Image<T> right(left.width(), left.height(), fill);
  for (i64 y = 0; y < left.height(); ++y)
    for (i64 x = 0; x < left.width(); ++x)
      if (x - shift >= 0 && x - shift < left.width()) right(x, y) = left(x - shift, y);
  return right;
}

// A smooth band-limited texture, evaluated at continuous x so that a
// sub-pixel shift is exact: sum of random 2-D sinusoids.
Image<float> smooth_texture(i64 w, i64 h, double shift, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> freq(0.15, 0.9), phase(0, 6.283185307179586);
  struct Wave { double fx, fy, ph; };
  std::vector<Wave> waves;
  for (int i = 0; i < 24; ++i) waves.push_back({freq(rng) * (i % 2 ? 1 : -1), freq(rng), phase(rng)});
  Image<float> img(w, h);
  for (i64 y = 0; y < h; ++y)
    for (i64 x = 0; x < w; ++x) {
      double v = 0;
      for (const Wave& wv : waves) v += std::sin(wv.fx * (x - shift) + wv.fy * y + wv.ph);
      img(x, y) = static_cast<float>(100.0 + 20.0 * v);
    }
  return img;
}

SgmOptions base_options(int dmin, int dmax) {
  SgmOptions o;
  o.dmin = dmin;
  o.dmax = dmax;
  o.speckle_max_size = 0;
  return o;
}

// Counts the non-border pixels (away from the census window and from the
// columns whose match leaves the right image) of an exact integer shift, and
// how many of them got exactly that shift.
std::pair<i64, i64> exact_shift_pixels(const Image<float>& disp, int shift) {
  i64 checked = 0, exact = 0;
  for (i64 y = 4; y < disp.height() - 4; ++y)
    for (i64 x = 5 + std::max(0, -shift); x < disp.width() - 5 - std::max(0, shift); ++x) {
      ++checked;
      exact += disp(x, y) == static_cast<float>(shift);
    }
  return {checked, exact};
}

// A random texture shifted by whole pixels, both costs, with 8 paths and with
// 16 (the knight-move directions too): every non-border pixel gets the shift.
TEST(Sgm, IntegerShiftGivesExactDisparity) {
  const i64 w = 160, h = 96;
  for (int paths : {8, 16}) {
    const Image<std::uint8_t> left = random_texture(w, h, paths == 8 ? 11 : 13);
    for (int shift : paths == 8 ? std::vector<int>{7, -5, 0} : std::vector<int>{6, -9}) {
      const Image<std::uint8_t> right = shifted(left, shift, std::uint8_t{0});
      for (SgmCost cost : {SgmCost::Census, SgmCost::AdGradient}) {
        SgmOptions o = base_options(-16, 15);
        o.cost = cost;
        o.paths = paths;
        o.subpixel = false;
        Image<float> disp(w, h);
        const SgmSummary s = sgm_match<std::uint8_t>(left.view(), right.view(), disp.view(), o);
        EXPECT_EQ(s.paths, paths);
        const auto [checked, exact] = exact_shift_pixels(disp, shift);
        EXPECT_EQ(exact, checked) << paths << " paths, shift " << shift << " cost " << sgm_cost_name(cost) << ": "
                                  << s.brief();
      }
    }
  }
}

// The extra paths change the result (they are aggregated), but on a pair
// with structure 16 paths stay as accurate as 8: a square of another
// disparity on a background.
TEST(Sgm, SixteenPathsDifferFromEightButAgreeOnTheSquare) {
  const i64 w = 160, h = 100;
  const Image<std::uint8_t> left = random_texture(w, h, 31);
  Image<std::uint8_t> right = shifted(left, -4, std::uint8_t{0});
  for (i64 y = 30; y < 70; ++y)
    for (i64 x = 50; x < 110; ++x) right(x, y) = left(x + 9, y);  // D = -9 inside
  SgmOptions o = base_options(-16, 8);
  Image<float> d8(w, h), d16(w, h);
  sgm_match<std::uint8_t>(left.view(), right.view(), d8.view(), o);
  o.paths = 16;
  sgm_match<std::uint8_t>(left.view(), right.view(), d16.view(), o);
  EXPECT_NE(std::memcmp(d8.data(), d16.data(), sizeof(float) * w * h), 0) << "16 paths gave the 8-path result";
  i64 inside = 0, right16 = 0, right8 = 0;
  for (i64 y = 34; y < 66; ++y)
    for (i64 x = 63; x < 105; ++x) {
      ++inside;
      right16 += std::abs(d16(x, y) + 9.0f) <= 0.5f;
      right8 += std::abs(d8(x, y) + 9.0f) <= 0.5f;
    }
  EXPECT_GE(double(right16) / inside, 0.98);
  EXPECT_GE(right16 + inside / 100, right8);
}

TEST(Sgm, IntegerShiftWithSubpixelStaysClose) {
  const i64 w = 160, h = 96;
  const Image<std::uint8_t> left = random_texture(w, h, 5);
  const Image<std::uint8_t> right = shifted(left, 9, std::uint8_t{0});
  Image<float> disp(w, h);
  sgm_match<std::uint8_t>(left.view(), right.view(), disp.view(), base_options(0, 31));
  double worst = 0, sum_abs = 0;
  i64 n = 0;
  for (i64 y = 4; y < h - 4; ++y)
    for (i64 x = 5; x < w - 5 - 9; ++x) {
      const double e = std::abs(double(disp(x, y)) - 9.0);
      worst = std::max(worst, e);
      sum_abs += e;
      ++n;
    }
  // The census cost curve around an exact match is not symmetric on random
  // texture, so the sub-pixel fit moves off the integer a little; the 3 x 3
  // median of the disparities removes most of that (without it: worst
  // 0.39, mean 0.075 with the parabola).
  EXPECT_LT(worst, 0.25);        // measured 0.18
  EXPECT_LT(sum_abs / n, 0.04);  // measured 0.026
  EXPECT_GT(sum_abs / n, 0.015);
}

struct SubpixelCase {
  double shift;
  double max_error, p99_error, mean_lo, mean_hi;
};

// Census costs lock towards integers: the mean error of a quarter-pixel
// shift is biased by about 0.10 px towards the nearest integer (measured;
// P1 adds a symmetric term to S around the winner, and larger P1 lock more).
class SgmSubpixel : public ::testing::TestWithParam<SubpixelCase> {};

TEST_P(SgmSubpixel, ShiftOfSmoothTexture) {
  const i64 w = 200, h = 120;
  const double shift = GetParam().shift;  // right(x) = f(x - shift): D = shift
  const Image<float> left = smooth_texture(w, h, 0.0, 3);
  const Image<float> right = smooth_texture(w, h, shift, 3);
  SgmOptions o = base_options(-12, 4);
  Image<float> disp(w, h);
  const SgmSummary s = sgm_match<float>(left.view(), right.view(), disp.view(), o);
  std::vector<double> errors;
  double sum = 0;
  i64 missing = 0;
  for (i64 y = 4; y < h - 4; ++y)
    for (i64 x = 8; x < w - 5; ++x) {
      if (std::isnan(disp(x, y))) {
        ++missing;
        continue;
      }
      const double e = double(disp(x, y)) - shift;
      errors.push_back(std::abs(e));
      sum += e;
    }
  std::sort(errors.begin(), errors.end());
  const double mean = sum / double(errors.size());
  // The LR check drops a few percent where the right-view winner is off by one.
  EXPECT_LT(double(missing) / double(missing + errors.size()), 0.05) << s.brief();
  EXPECT_LT(errors.back(), GetParam().max_error);
  EXPECT_LT(errors[errors.size() * 99 / 100], GetParam().p99_error);
  EXPECT_GT(mean, GetParam().mean_lo);
  EXPECT_LT(mean, GetParam().mean_hi);
}

// Measured (max, p99, mean) with the equiangular fit and the 3 x 3 median:
// -3.5: 0.37, 0.20, 0.000; -3.25: 0.38, 0.28, 0.101; -3.0: 0.24, 0.17, 0.000
// (with the parabola and no median: 0.65, 0.46, 0.000; 0.50, 0.40, 0.160;
// 0.30, 0.22, 0.000): less noise, and less locking of quarter shifts.
INSTANTIATE_TEST_SUITE_P(Shifts, SgmSubpixel,
                         ::testing::Values(SubpixelCase{-3.5, 0.45, 0.27, -0.05, 0.05},
                                           SubpixelCase{-3.25, 0.48, 0.36, 0.05, 0.16},
                                           SubpixelCase{-3.0, 0.3, 0.22, -0.05, 0.05}));

TEST(Sgm, SimdPathsAreBitIdentical) {
  const i64 w = 150, h = 70;
  const Image<std::uint8_t> left = random_texture(w, h, 21);
  Image<std::uint8_t> right = shifted(left, -6, std::uint8_t{17});
  // Some structure so that the smoothness terms and ties matter.
  for (i64 y = 20; y < 50; ++y)
    for (i64 x = 40; x < 90; ++x) right(x, y) = left(std::min<i64>(x + 11, w - 1), y);
  int compared = 0;
  for (SimdPath simd : {SimdPath::Avx2, SimdPath::Avx512}) {
    if (!simd_path_supported(simd)) continue;
    for (SgmCost cost : {SgmCost::Census, SgmCost::AdGradient})
      for (int paths : {4, 8, 16})
        // Padded ranges of 32, 64, 96, 128 and 256 lanes: the row sweep and
        // the winner-takes-all have loops compiled for some numbers of
        // lane chunks and a general loop for the others.
        for (auto range : {std::pair{-24, 20}, std::pair{-40, 23}, std::pair{-10, 5}, std::pair{-50, 40},
                           std::pair{-64, 63}, std::pair{-130, 125}}) {
          SgmOptions o = base_options(range.first, range.second);
          o.cost = cost;
          o.paths = paths;
          o.speckle_max_size = 20;
          Image<float> ref(w, h), out(w, h), ref_r(w, h), out_r(w, h);
          o.simd = SimdPath::Portable;
          sgm_match<std::uint8_t>(left.view(), right.view(), ref.view(), o, ref_r.view());
          o.simd = simd;
          const SgmSummary s = sgm_match<std::uint8_t>(left.view(), right.view(), out.view(), o, out_r.view());
          EXPECT_EQ(s.simd, simd);
          EXPECT_EQ(std::memcmp(ref.data(), out.data(), sizeof(float) * w * h), 0)
              << simd_path_name(simd) << " " << sgm_cost_name(cost) << " paths " << paths;
          EXPECT_EQ(std::memcmp(ref_r.data(), out_r.data(), sizeof(float) * w * h), 0)
              << "right view, " << simd_path_name(simd) << " " << sgm_cost_name(cost) << " paths " << paths;
          ++compared;
        }
  }
  EXPECT_GT(compared, 0) << "no SIMD path on this CPU to compare with the portable one";
}

// Float views go through each SIMD path's own normalization (to 0..255)
// and census loops: values on the rounding edges of the normalization
// (k + 0.5, just below it, the clamps at 0.5 and 254.5), out of range, inf
// and NaN give the same disparities on every path.
TEST(Sgm, SimdPathsAreBitIdenticalOnFloatEdgeValues) {
  const i64 w = 160, h = 60;
  const float edges[] = {0.5f, 0.49999997f, 1.5f, 2.4999998f, 127.5f, 128.49998f, 254.5f, 254.49998f, 255.0f,
                         300.0f, -5.0f, 1e30f, std::numeric_limits<float>::infinity(),
                         -std::numeric_limits<float>::infinity(), std::numeric_limits<float>::quiet_NaN()};
  const Image<std::uint8_t> texture = random_texture(w + 16, h, 5);
  Image<float> left(w, h), right(w, h);
  for (i64 y = 0; y < h; ++y)
    for (i64 x = 0; x < w; ++x) {
      // Mostly texture (so that matching has something to find), one pixel
      // in five an edge value.
      const std::uint8_t t = texture(x + 8, y);
      left(x, y) = t % 5 == 0 ? edges[t % std::size(edges)] : float(t) + 0.5f;
      const std::uint8_t u = texture(x + 13, y);  // the left view shifted by -5
      right(x, y) = u % 5 == 0 ? edges[u % std::size(edges)] : float(u) + 0.5f;
    }
  int compared = 0;
  for (SimdPath simd : {SimdPath::Avx2, SimdPath::Avx512}) {
    if (!simd_path_supported(simd)) continue;
    SgmOptions o = base_options(-12, 3);
    o.intensity_min = 0;
    o.intensity_max = 255;
    o.p2_gradient_scale = 1;  // P2 = p2 / (1 + |dI|): one intensity level changes it a lot
    Image<float> ref(w, h), out(w, h);
    o.simd = SimdPath::Portable;
    const SgmSummary r = sgm_match<float>(left.view(), right.view(), ref.view(), o);
    o.simd = simd;
    const SgmSummary s = sgm_match<float>(left.view(), right.view(), out.view(), o);
    EXPECT_GT(r.valid, w * h / 2) << "the pair should mostly match";
    EXPECT_EQ(s.valid, r.valid) << simd_path_name(simd);
    EXPECT_EQ(std::memcmp(ref.data(), out.data(), sizeof(float) * w * h), 0) << simd_path_name(simd);
    ++compared;
  }
  EXPECT_GT(compared, 0) << "no SIMD path on this CPU to compare with the portable one";
}

// The same intensities as 8-bit, 16-bit and float views give the same
// disparities: the integer views normalize through a table and the float
// view by arithmetic, and each type has its own census transform loop per
// SIMD path. 300 x 240 pixels exceed 65536, so the 16-bit table is used.
TEST(Sgm, PixelTypesGiveTheSameDisparities) {
  const i64 w = 300, h = 240;
  const Image<std::uint8_t> left8 = random_texture(w, h, 33);
  const Image<std::uint8_t> right8 = shifted(left8, -5, std::uint8_t{90});
  Image<std::uint16_t> left16(w, h), right16(w, h);
  Image<float> leftf(w, h), rightf(w, h);
  for (i64 y = 0; y < h; ++y)
    for (i64 x = 0; x < w; ++x) {
      left16(x, y) = left8(x, y);
      right16(x, y) = right8(x, y);
      leftf(x, y) = left8(x, y);
      rightf(x, y) = right8(x, y);
    }
  for (SimdPath simd : {SimdPath::Portable, SimdPath::Avx2, SimdPath::Avx512}) {
    if (!simd_path_supported(simd)) continue;
    SgmOptions o = base_options(-12, 3);
    o.intensity_min = 0;
    o.intensity_max = 255;
    o.simd = simd;
    Image<float> d8(w, h), d16(w, h), df(w, h);
    sgm_match<std::uint8_t>(left8.view(), right8.view(), d8.view(), o);
    sgm_match<std::uint16_t>(left16.view(), right16.view(), d16.view(), o);
    sgm_match<float>(leftf.view(), rightf.view(), df.view(), o);
    EXPECT_EQ(std::memcmp(d8.data(), d16.data(), sizeof(float) * w * h), 0) << simd_path_name(simd);
    EXPECT_EQ(std::memcmp(d8.data(), df.data(), sizeof(float) * w * h), 0) << simd_path_name(simd);
  }
}

// Background at D = -2, a foreground square at D = -10 (closer). The 8
// background columns just left of the square are hidden in the right view.
TEST(Sgm, LeftRightCheckRejectsOccludedPixels) {
  const i64 w = 200, h = 120;
  const Image<std::uint8_t> background = random_texture(w + 20, h, 7);
  const Image<std::uint8_t> foreground = random_texture(w + 20, h, 8);
  const i64 fx0 = 80, fx1 = 140, fy0 = 30, fy1 = 90;
  auto in_square = [&](i64 x, i64 y) { return x >= fx0 && x < fx1 && y >= fy0 && y < fy1; };
  Image<std::uint8_t> left(w, h), right(w, h);
  for (i64 y = 0; y < h; ++y)
    for (i64 x = 0; x < w; ++x) {
      left(x, y) = in_square(x, y) ? foreground(x, y) : background(x, y);
      // right(q) shows the left point p = q - D.
      right(x, y) = in_square(x + 10, y) ? foreground(x + 10, y) : background(x + 2, y);
    }
  SgmOptions o = base_options(-20, 4);
  Image<float> checked(w, h), unchecked(w, h);
  const SgmSummary s = sgm_match<std::uint8_t>(left.view(), right.view(), checked.view(), o);
  o.lr_max_diff = -1;
  sgm_match<std::uint8_t>(left.view(), right.view(), unchecked.view(), o);
  i64 occluded = 0, rejected = 0, valid_unchecked = 0;
  for (i64 y = fy0 + 4; y < fy1 - 4; ++y)
    for (i64 x = fx0 - 8; x < fx0; ++x) {
      ++occluded;
      rejected += std::isnan(checked(x, y));
      valid_unchecked += !std::isnan(unchecked(x, y));
    }
  EXPECT_GE(double(rejected) / occluded, 0.9) << s.brief();
  // Measured 0.80 (the uniqueness test drops the rest).
  EXPECT_GE(double(valid_unchecked) / occluded, 0.7) << "without the check the occluded pixels get a disparity";
  // Visible pixels keep their true disparity.
  i64 visible = 0, right_disp = 0;
  for (i64 y = fy0 + 4; y < fy1 - 4; ++y)
    for (i64 x = 20; x < fx0 - 12; ++x) {
      ++visible;
      right_disp += std::abs(checked(x, y) + 2.0f) <= 0.5f;
    }
  for (i64 y = fy0 + 4; y < fy1 - 4; ++y)
    for (i64 x = fx0 + 4; x < fx1 - 4; ++x) {
      ++visible;
      right_disp += std::abs(checked(x, y) + 10.0f) <= 0.5f;
    }
  EXPECT_GE(double(right_disp) / visible, 0.99);
}

TEST(Sgm, RightDisparityIsTheNegatedMatch) {
  const i64 w = 120, h = 60;
  const Image<std::uint8_t> left = random_texture(w, h, 2);
  const Image<std::uint8_t> right = shifted(left, 6, std::uint8_t{0});
  SgmOptions o = base_options(0, 15);
  o.subpixel = false;
  Image<float> disp(w, h), rdisp(w, h);
  sgm_match<std::uint8_t>(left.view(), right.view(), disp.view(), o, rdisp.view());
  for (i64 y = 4; y < h - 4; ++y)
    for (i64 x = 12; x < w - 5; ++x) ASSERT_EQ(rdisp(x, y), -6.0f) << "at " << x << "," << y;
}

TEST(Sgm, ViewsInGlobalCoordinates) {
  // The same pair placed at an offset in the chip gives the same disparities.
  const i64 w = 100, h = 50;
  const Image<std::uint8_t> left = random_texture(w, h, 4);
  const Image<std::uint8_t> right = shifted(left, 3, std::uint8_t{0});
  SgmOptions o = base_options(-4, 8);
  Image<float> a(w, h);
  sgm_match<std::uint8_t>(left.view(), right.view(), a.view(), o);
  const Rect moved{1000, 2000, w, h};
  View<const std::uint8_t> lm(left.data(), moved, w), rm(right.data(), moved, w);
  Image<float> b(moved);
  sgm_match<std::uint8_t>(lm, rm, b.view(), o);
  EXPECT_EQ(std::memcmp(a.data(), b.data(), sizeof(float) * w * h), 0);
}

// A left view whose matches all fall beside the right view (a tile far from
// its secondary window, on either side, the right view also missing the
// first rows): every pixel is rejected at the border, on both costs, and
// nothing is read outside the right view's buffers.
TEST(Sgm, MatchesBesideTheRightViewAreRejectedAtTheBorder) {
  const i64 w = 40, h = 24;
  const Image<std::uint8_t> left = random_texture(w, h, 9), right = random_texture(w, h, 10);
  for (const auto& [lx, rx] : {std::pair<i64, i64>{i64{1} << 30, 0}, std::pair<i64, i64>{0, i64{1} << 30}})
    for (SgmCost cost : {SgmCost::Census, SgmCost::AdGradient}) {
      const View<const std::uint8_t> lv(left.data(), Rect{lx, 0, w, h}, w), rv(right.data(), Rect{rx, 3, w, h}, w);
      SgmOptions o = base_options(-8, 8);
      o.cost = cost;
      Image<float> disp(lv.rect()), rdisp(rv.rect());
      const SgmSummary s = sgm_match<std::uint8_t>(lv, rv, disp.view(), o, rdisp.view());
      EXPECT_EQ(s.valid, 0) << s.brief();
      EXPECT_EQ(s.rejected_border, w * h) << s.brief();
      for (i64 i = 0; i < w * h; ++i) {
        ASSERT_TRUE(std::isnan(disp.data()[i])) << i;
        ASSERT_TRUE(std::isnan(rdisp.data()[i])) << i;
      }
    }
}

TEST(Sgm, RejectsBadOptionsAndViews) {
  const Image<std::uint8_t> img = random_texture(40, 30, 1);
  Image<float> disp(40, 30);
  SgmOptions o;
  o.dmin = 5;
  o.dmax = 4;
  EXPECT_THROW(sgm_match<std::uint8_t>(img.view(), img.view(), disp.view(), o), InputError);
  // validate() throws InputError naming the option, its value and what is
  // allowed.
  auto message = [](const SgmOptions& bad) -> std::string {
    try {
      bad.validate();
    } catch (const InputError& e) {
      return e.what();
    }
    return "no error";
  };
  EXPECT_EQ(message(o), "sgm option dmin = 5: must be <= dmax = 4");
  o = SgmOptions{};
  o.p2 = o.p1;
  EXPECT_EQ(message(o), "sgm option p2 = 7: must be > p1 = 7 and <= 1000");
  EXPECT_EQ(message(SgmOptions{.census_width = 8}), "sgm option census_width = 8: must be odd, 3..9");
  EXPECT_NE(message(SgmOptions{.paths = 12}).find("paths = 12"), std::string::npos);
  EXPECT_NE(message(SgmOptions{.dmin = -2001}).find("dmin = -2001"), std::string::npos);
  EXPECT_NE(message(SgmOptions{.intensity_min = 0}).find("intensity_max"), std::string::npos);
  EXPECT_NE(message(SgmOptions{.uniqueness_ratio = 1}).find("uniqueness_ratio = 1"), std::string::npos);
  EXPECT_NO_THROW(SgmOptions{}.validate());
  Image<float> big(Rect{0, 0, 41, 30});
  EXPECT_THROW(sgm_match<std::uint8_t>(img.view(), img.view(), big.view(), SgmOptions{}), InputError);
  EXPECT_THROW(parse_sgm_cost("sad"), InputError);
}


// --- The steps, in isolation ------------------------------------------------

TEST(SgmSteps, IntensityRangeIsTheSetOneOrTheFiniteRangeOfTheLeftView) {
  const float inf = std::numeric_limits<float>::infinity();
  Image<float> img(4, 2);
  const float values[] = {3.0f, kNaN, 10.0f, -inf, inf, 5.5f, 7.0f, kNaN};
  std::copy(std::begin(values), std::end(values), img.data());
  SgmOptions o;
  detail::IntensityRange r = detail::intensity_range(img.cview(), o);
  EXPECT_EQ(r.lo, 3.0);  // NaN and +-inf are not intensities
  EXPECT_EQ(r.hi, 10.0);
  o.intensity_min = -2;
  o.intensity_max = 300;
  r = detail::intensity_range(img.cview(), o);
  EXPECT_EQ(r.lo, -2.0);
  EXPECT_EQ(r.hi, 300.0);
  // A constant view: [v, v + 1]; no finite value at all: [0, 1].
  const Image<float> flat(3, 3, 42.0f);
  r = detail::intensity_range(flat.cview(), SgmOptions{});
  EXPECT_EQ(r.lo, 42.0);
  EXPECT_EQ(r.hi, 43.0);
  Image<float> none(3, 1);
  none(0, 0) = kNaN;
  none(1, 0) = inf;
  none(2, 0) = -inf;
  r = detail::intensity_range(none.cview(), SgmOptions{});
  EXPECT_EQ(r.lo, 0.0);
  EXPECT_EQ(r.hi, 1.0);
  Image<std::uint16_t> u16(2, 1);
  u16(0, 0) = 700;
  u16(1, 0) = 65535;
  r = detail::intensity_range(u16.cview(), SgmOptions{});
  EXPECT_EQ(r.lo, 700.0);
  EXPECT_EQ(r.hi, 65535.0);
}

TEST(SgmSteps, P2TableFallsWithTheIntensityStepAndStaysAtLeastP1) {
  SgmOptions o;
  o.p1 = 7;
  o.p2 = 100;
  o.p2_gradient_scale = 0;  // no adaptation
  detail::P2Table t = detail::p2_table(o);
  for (int i = 0; i < 256; ++i) ASSERT_EQ(t.p2[i], 100) << i;
  o.p2_gradient_scale = 32;
  t = detail::p2_table(o);
  EXPECT_EQ(t.p2[0], 100);
  EXPECT_EQ(t.p2[32], 50);       // P2 g / (g + dI) = 100 * 32 / 64
  EXPECT_EQ(t.p2[96], 25);
  EXPECT_EQ(t.p2[255], 11);      // 11.15
  for (int i = 1; i < 256; ++i) ASSERT_LE(t.p2[i], t.p2[i - 1]) << i;
  o.p2_gradient_scale = 1;
  t = detail::p2_table(o);
  EXPECT_EQ(t.p2[12], 8);        // 7.69 rounds to 8
  EXPECT_EQ(t.p2[13], 7);        // 7.14
  EXPECT_EQ(t.p2[200], 7);       // 0.50, raised to P1
  o.p1 = 1;
  o.p2 = 5;
  o.p2_gradient_scale = 2;
  t = detail::p2_table(o);
  EXPECT_EQ(t.p2[2], 3);         // 2.5: half away from zero
}

TEST(SgmSteps, RightSpanIsTheIndicesWithARightPixel) {
  // The left view starts at x = 100 and dmin = -10: index i looks at right x = 90 + i.
  const i64 first_rx = 90;
  const int row_len = 64;  // 32 pixels + 32 padded disparities
  const Rect right{80, 20, 50, 10};  // right x 80..129, rows 20..29
  detail::RightSpan s = detail::right_span(25, first_rx, row_len, right);
  EXPECT_EQ(s.begin, 0);
  EXPECT_EQ(s.end, 40);  // x = 129 is index 39
  EXPECT_EQ(s.offset, std::size_t{5 * 50 + 10});  // row 5 of the view, x = 90
  // Clipped on the left: the right view starts at x = 95, index 5.
  s = detail::right_span(20, first_rx, row_len, Rect{95, 20, 100, 10});
  EXPECT_EQ(s.begin, 5);
  EXPECT_EQ(s.end, row_len);
  EXPECT_EQ(s.offset, std::size_t{0});
  // Rows above and below the right view, and right views beside every
  // index: nothing, and an offset that keeps reads inside the view.
  for (const auto& [row, r] : {std::pair<i64, Rect>{19, right}, std::pair<i64, Rect>{30, right},
                               std::pair<i64, Rect>{25, Rect{0, 20, 90, 10}},
                               std::pair<i64, Rect>{25, Rect{90 + row_len, 20, 10, 10}}}) {
    s = detail::right_span(row, first_rx, row_len, r);
    EXPECT_EQ(s.begin, 0) << row << " " << r;
    EXPECT_EQ(s.end, 0) << row << " " << r;
    EXPECT_EQ(s.offset, std::size_t{0}) << row << " " << r;
  }
}

// Regions of at most max_size pixels go (cv::filterSpeckles' rule), larger
// ones stay; neighbours within max_diff join a region; NaN pixels are no
// region and are not counted.
// Step 5: the 3 x 3 median of the valid values where more than half of the
// (clipped) neighbourhood is valid, the mean of the two middle values for an
// even count, NaN elsewhere; the counts of filled holes and removed values.
TEST(SgmSteps, MedianFilterTakesTheMedianOfTheValidNeighbours) {
  const float n = kNaN;
  constexpr int W = 4, H = 3;
  std::vector<float> d = {1, 2, 3, n,   //
                          4, n, 6, n,   //
                          7, 8, 100, n};
  std::vector<float> scratch(detail::median_scratch_floats(W));
  const detail::MedianCounts c = detail::median_filter_3x3(d.data(), W, H, scratch.data());
  // (0, 0): {1, 2, 4} of 4 present; (1, 1): {1, 2, 3, 4, 6, 7, 8, 100} of 9:
  // (4 + 6) / 2; (2, 0): {2, 3, 6} of 6: not more than half, NaN; (3, 1):
  // {3, 6, 100} of 6: NaN; (2, 2): {6, 8, 100} of 6: NaN.
  const std::vector<float> want = {2, 3, n, n,  //
                                   4, 5, 6, n,  //
                                   7, 7, n, n};
  for (int i = 0; i < W * H; ++i) {
    if (std::isnan(want[i])) EXPECT_TRUE(std::isnan(d[i])) << i << ": " << d[i];
    else EXPECT_EQ(d[i], want[i]) << i;
  }
  EXPECT_EQ(c.filled, 1);   // (1, 1)
  EXPECT_EQ(c.removed, 2);  // (2, 0) and (2, 2)
}

TEST(SgmSteps, RemoveSpecklesDropsRegionsOfAtMostMaxSizePixels) {
  const int w = 12, h = 8, max_size = 4;
  Image<float> disp(w, h, 3.0f);  // the background: one region of its own
  for (i64 x = 1; x < 3; ++x)
    for (i64 y = 1; y < 3; ++y) disp(x, y) = 9.0f;  // 4 pixels: removed
  for (i64 x = 6; x < 11; ++x) disp(x, 2) = 15.0f + 0.75f * float(x % 2);  // 5 pixels joined by steps of 0.75: kept
  disp(8, 5) = -4.0f;                                // 1 pixel: removed
  disp(9, 5) = kNaN;                                 // stays NaN, not counted
  std::vector<short> fixed(static_cast<std::size_t>(w * h));
  std::vector<std::uint8_t> buffer(detail::speckle_buffer_bytes(w, h));
  const i64 removed = detail::remove_speckles(disp.data(), w, h, max_size, 1.0,
                                              detail::portable_kernels().disparity_fixed_point, fixed.data(),
                                              buffer.data());
  EXPECT_EQ(removed, 5);
  EXPECT_TRUE(std::isnan(disp(1, 1)) && std::isnan(disp(2, 2)) && std::isnan(disp(8, 5)));
  EXPECT_TRUE(std::isnan(disp(9, 5)));
  EXPECT_EQ(disp(6, 2), 15.0f);
  EXPECT_EQ(disp(7, 2), 15.75f);
  EXPECT_EQ(disp(0, 0), 3.0f);
  i64 nan = 0;
  for (i64 i = 0; i < w * h; ++i) nan += std::isnan(disp.data()[i]);
  EXPECT_EQ(nan, 6);
}

TEST(SgmSteps, RightDisparityIsReadAtIndexXMinusFirstRx) {
  // Two left rows (y = 10, 11) of row_len = 4 indices; index i is right x = 7 + i.
  const Rect left{50, 10, 2, 2};
  const std::vector<float> rows = {1, 2, 3, 4, 5, 6, 7, 8};
  Image<float> out(Rect{6, 9, 7, 3}, -100.0f);  // x 6..12, rows 9..11
  detail::write_right_disparity(rows.data(), left, 7, 4, out.view());
  for (i64 x = 6; x < 13; ++x) {
    EXPECT_TRUE(std::isnan(out(x, 9))) << x;  // not a left row
    const bool inside = x >= 7 && x < 11;
    for (i64 y = 10; y < 12; ++y) {
      if (inside) EXPECT_EQ(out(x, y), rows[static_cast<std::size_t>((y - 10) * 4 + (x - 7))]) << x << "," << y;
      else EXPECT_TRUE(std::isnan(out(x, y))) << x << "," << y;
    }
  }
}

// One row of the winner-takes-all and its checks (steps 3 and 4, the ISA
// units' wta_row) on a hand-made S of 5 pixels and 4 disparities (dmin = -1),
// on every SIMD path: ties go to the least d (left) and the least x (right),
// the uniqueness test ignores best - 1..best + 1, the left-right check
// compares D(p) with D_R(p + round(D(p))).
struct WtaRow {
  static constexpr int W = 5, D = 4, dp = detail::kLanes, row_len = W + dp, dmin = -1;
  PageBuffer block{i64{1} << 16};
  Arena arena{block.data(), block.size()};
  detail::WtaCounts counts;
  detail::WtaArgs a;
  std::uint16_t* sum = arena.take<std::uint16_t>(W * dp);
  std::uint8_t* left_valid = arena.take<std::uint8_t>(W);
  std::uint16_t* floor = arena.take<std::uint16_t>(row_len);

  WtaRow() {
    const std::uint16_t s[W][D] = {{9, 5, 5, 7}, {5, 8, 1, 4}, {2, 9, 9, 2}, {7, 7, 1, 7}, {7, 0, 9, 9}};
    for (int x = 0; x < W; ++x)
      for (int d = 0; d < dp; ++d) sum[x * dp + d] = d < D ? s[x][d] : std::uint16_t{3000};  // padded lanes: large
    std::fill_n(left_valid, W, std::uint8_t{1});
    std::fill_n(floor, row_len, std::uint16_t{0});
    a.width = W;
    a.dp = dp;
    a.disparities = D;
    a.dmin = dmin;
    a.sum = sum;
    a.left_valid = left_valid;
    a.right_begin = 0;
    a.right_end = row_len;
    a.right_floor = floor;
    a.unique_factor = 1.0 - 0.05;
    a.lr_max_diff = 0.5;
    a.best = arena.take<std::uint16_t>(W);
    a.best_cost = arena.take<std::uint16_t>(W);
    a.second_cost = arena.take<std::uint16_t>(W);
    a.cost_below = arena.take<std::uint16_t>(W);
    a.cost_above = arena.take<std::uint16_t>(W);
    a.right_min = arena.take<std::uint16_t>(row_len);
    a.right_best = arena.take<std::uint16_t>(row_len);
    a.window_min = arena.take<std::uint16_t>(dp);
    a.window_best = arena.take<std::uint16_t>(dp);
    a.winner_valid = arena.take<std::uint8_t>(row_len);
    a.right_below = arena.take<std::uint16_t>(row_len);
    a.right_above = arena.take<std::uint16_t>(row_len);
    a.match_floor = arena.take<std::uint16_t>(W);
    a.disparity = arena.take<float>(W);
    a.right_disparity = arena.take<float>(row_len);
    a.counts = &counts;
  }
};

// Expects `got` (n values) to equal `want`, NaN matching NaN.
void expect_disparities(const float* got, const std::vector<float>& want, const std::string& what) {
  for (std::size_t i = 0; i < want.size(); ++i) {
    if (std::isnan(want[i])) EXPECT_TRUE(std::isnan(got[i])) << what << " [" << i << "] = " << got[i];
    else EXPECT_EQ(got[i], want[i]) << what << " [" << i << "]";
  }
}

TEST(SgmSteps, WinnerTakesAllRowFollowsItsTieRulesAndChecks) {
  const float n = kNaN;
  for (SimdPath simd : {SimdPath::Portable, SimdPath::Avx2, SimdPath::Avx512}) {
    if (!simd_path_supported(simd)) continue;
    const detail::SgmKernels& k = simd == SimdPath::Avx512 ? detail::avx512_kernels()
                                  : simd == SimdPath::Avx2 ? detail::avx2_kernels()
                                                           : detail::portable_kernels();
    const std::string path = simd_path_name(simd);
    {
      // x = 0: d = 1 and 2 tie, the first wins; x = 2: its best (2) ties with
      // a lane outside best - 1..best + 1: not unique; x = 3: D = 1 points at
      // index 5, whose winner is x = 4 (D_R = 0): |1 + 0| > 0.5, rejected.
      // Right index 1: (x, d) = (0, 1) and (1, 0) tie, the first x wins;
      // index 2: x = 2 (not unique) offers no candidate, so (0, 2) wins.
      WtaRow r;
      k.wta(r.a);
      expect_disparities(r.a.disparity, {0, 1, n, n, 0}, path + " left");
      std::vector<float> right = {1, 0, -1, -1, -2, 0, -2, -2};
      right.resize(WtaRow::row_len, n);  // beyond: only padded lanes or no candidate
      expect_disparities(r.a.right_disparity, right, path + " right");
      EXPECT_EQ(r.counts.input, 0) << path;
      EXPECT_EQ(r.counts.border, 0) << path;
      EXPECT_EQ(r.counts.uniqueness, 1) << path;
      EXPECT_EQ(r.counts.lr, 1) << path;
    }
    {
      // Index 3 (the match of x = 1) has no valid right pixel, x = 4 is an
      // invalid left pixel (so is the right winner it was: index 5 and 7),
      // and the right pixels end before index 7.
      WtaRow r;
      r.floor[3] = 48;
      r.left_valid[4] = 0;
      r.a.right_end = 7;
      k.wta(r.a);
      expect_disparities(r.a.disparity, {0, n, n, n, n}, path + " left, checks");
      std::vector<float> right = {1, 0, -1, -1, -2, n, -2, n};
      right.resize(WtaRow::row_len, n);
      expect_disparities(r.a.right_disparity, right, path + " right, checks");
      EXPECT_EQ(r.counts.input, 1) << path;
      EXPECT_EQ(r.counts.border, 1) << path;
      EXPECT_EQ(r.counts.uniqueness, 1) << path;
      EXPECT_EQ(r.counts.lr, 1) << path;  // x = 3: D_R at index 5 is unknown
    }
    {
      // The left-right check tries both integers around a sub-pixel D: with
      // S(3, 3) = 3, x = 3 has D = 1 + 4 / 12; index 5 (its winner d = 2)
      // belongs to x = 4 (d_R = 1, |1 - 2| > 0.5), but index 6 (d = 3, the
      // side of the offset) is x = 3's own: confirmed, kept.
      WtaRow r;
      r.sum[3 * WtaRow::dp + 3] = 3;
      r.a.subpixel = true;
      r.a.equiangular = true;
      k.wta(r.a);
      expect_disparities(r.a.disparity,
                         {static_cast<float>(0 + 4.0 / 8), static_cast<float>(1 + 4.0 / 14), n,
                          static_cast<float>(1 + 4.0 / 12), static_cast<float>(0 - 2.0 / 18)},
                         path + " left-right on both integers");
      EXPECT_EQ(r.counts.lr, 0) << path;
      EXPECT_EQ(r.counts.uniqueness, 1) << path;
    }
    {
      // Sub-pixel fits without the left-right check: a parabola through
      // S(d - 1), S(d), S(d + 1), and two lines of opposite slopes.
      WtaRow r;
      r.a.lr_max_diff = -1;
      r.a.subpixel = true;
      k.wta(r.a);
      expect_disparities(r.a.disparity,
                         {static_cast<float>(0 + 4.0 / 8), static_cast<float>(1 + 4.0 / 20), n, 1.0f,
                          static_cast<float>(0 - 2.0 / 32)},
                         path + " parabola");
      WtaRow e;
      e.a.lr_max_diff = -1;
      e.a.subpixel = true;
      e.a.equiangular = true;
      k.wta(e.a);
      expect_disparities(e.a.disparity,
                         {static_cast<float>(0 + 4.0 / 8), static_cast<float>(1 + 4.0 / 14), n, 1.0f,
                          static_cast<float>(0 - 2.0 / 18)},
                         path + " equiangular");
    }
  }
}

// --- MGM aggregation ---------------------------------------------------------

SgmOptions mgm_options(int dmin, int dmax) {
  SgmOptions o = base_options(dmin, dmax);
  o.aggregation = SgmAggregation::Mgm;
  return o;
}

// MGM's recursion computed naively over a whole cost volume (every path's
// costs of every pixel kept), in the first pass's frame: rows top-down,
// left to right, predecessors by kMgmSteps, a missing one replaced by the
// other, none: L = C. Returns S = the sum of the 4 paths, W x H x dp.
std::vector<std::uint16_t> naive_mgm_pass(const std::vector<std::uint16_t>& cost, const std::vector<std::uint8_t>& inten,
                                          int W, int H, int dp, int p1, const detail::P2Table& p2) {
  const std::size_t n = static_cast<std::size_t>(W) * H * dp;
  std::vector<std::vector<int>> L(detail::kMgmPaths, std::vector<int>(n));
  std::vector<std::uint16_t> S(n, 0);
  auto at = [&](int x, int y) { return (static_cast<std::size_t>(y) * W + x) * dp; };
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x)
      for (int k = 0; k < detail::kMgmPaths; ++k) {
        std::vector<int> t[2];
        bool exists[2];
        for (int j = 0; j < 2; ++j) {
          const detail::MgmStep st = detail::kMgmSteps[k][j];
          const int qx = x - st.dx, qy = y - st.dy;
          exists[j] = qx >= 0 && qx < W && qy >= 0;
          if (!exists[j]) continue;
          const int* q = &L[k][at(qx, qy)];
          const int qmin = *std::min_element(q, q + dp);
          const int pen2 = p2.p2[std::abs(int(inten[y * W + x]) - int(inten[qy * W + qx]))];
          t[j].resize(dp);
          for (int d = 0; d < dp; ++d) {
            int m = std::min(q[d], qmin + pen2);
            if (d > 0) m = std::min(m, q[d - 1] + p1);
            if (d + 1 < dp) m = std::min(m, q[d + 1] + p1);
            t[j][d] = m - qmin;
          }
        }
        if (!exists[0] && !exists[1]) t[0] = t[1] = std::vector<int>(dp, 0);
        else if (!exists[0]) t[0] = t[1];
        else if (!exists[1]) t[1] = t[0];
        for (int d = 0; d < dp; ++d) {
          const std::size_t i = at(x, y) + d;
          L[k][i] = cost[i] + (t[0][d] + t[1][d] + 1) / 2;
          S[i] = static_cast<std::uint16_t>(S[i] + L[k][i]);
        }
      }
  return S;
}

// The MGM row sweep of each SIMD path (both passes) against the naive
// recursion on a random cost volume with padded lanes, random intensities
// and an adapted P2: pass 2 runs bottom-up, right to left, so it equals the
// naive pass on the volume turned by 180 degrees.
TEST(SgmSteps, MgmRowSweepEqualsTheNaiveRecursion) {
  const int W = 37, H = 9, D = 45, dp = 64;
  std::mt19937 rng(5);
  std::uniform_int_distribution<int> cdist(0, 63), idist(0, 255);
  std::vector<std::uint16_t> cost(static_cast<std::size_t>(W) * H * dp);
  std::vector<std::uint8_t> inten(static_cast<std::size_t>(W) * H);
  for (std::size_t i = 0; i < cost.size(); ++i) cost[i] = i % dp < D ? static_cast<std::uint16_t>(cdist(rng)) : detail::kPadCost;
  for (auto& v : inten) v = static_cast<std::uint8_t>(idist(rng));
  SgmOptions o = mgm_options(0, D - 1);
  o.p1 = 9;
  o.p2 = 70;
  o.p2_gradient_scale = 16;
  const detail::P2Table p2 = detail::p2_table(o);
  // The volume turned by 180 degrees: pixel (x, y) -> (W - 1 - x, H - 1 - y).
  std::vector<std::uint16_t> cost_r(cost.size());
  std::vector<std::uint8_t> inten_r(inten.size());
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      const std::size_t a = static_cast<std::size_t>(y) * W + x, b = static_cast<std::size_t>(H - 1 - y) * W + (W - 1 - x);
      inten_r[b] = inten[a];
      std::copy_n(&cost[a * dp], dp, &cost_r[b * dp]);
    }
  const std::vector<std::uint16_t> want1 = naive_mgm_pass(cost, inten, W, H, dp, o.p1, p2);
  const std::vector<std::uint16_t> want2_turned = naive_mgm_pass(cost_r, inten_r, W, H, dp, o.p1, p2);
  for (SimdPath simd : {SimdPath::Portable, SimdPath::Avx2, SimdPath::Avx512}) {
    if (!simd_path_supported(simd)) continue;
    const detail::SgmKernels& k = simd == SimdPath::Avx512 ? detail::avx512_kernels()
                                  : simd == SimdPath::Avx2 ? detail::avx2_kernels()
                                                           : detail::portable_kernels();
    const std::size_t row = static_cast<std::size_t>(W) * dp;
    PageBuffer block(i64{1} << 22);
    Arena arena(block.data(), block.size());
    detail::MgmArgs a;
    a.width = W;
    a.dp = dp;
    a.stride = dp;
    a.p1 = static_cast<std::uint16_t>(o.p1);
    a.p2_table = p2.p2;
    a.h_p2 = arena.take<std::uint16_t>(W);
    std::uint16_t* zero = arena.take<std::uint16_t>(dp);
    std::fill_n(zero, dp, std::uint16_t{0});
    a.zero = zero;
    for (detail::MgmPath& m : a.paths) {
      m.path = arena.take<std::uint16_t>(row);
      m.path_min = arena.take<std::uint16_t>(W);
      m.ring = arena.take<std::uint16_t>(2 * dp);
      for (int j = 0; j < 2; ++j) {
        m.pred_min[j] = arena.take<std::uint16_t>(W);
        m.pred_min_p2[j] = arena.take<std::uint16_t>(W);
      }
    }
    std::uint16_t* sum = arena.take<std::uint16_t>(cost.size());
    std::uint16_t* sum_row = arena.take<std::uint16_t>(row);
    std::vector<std::uint16_t> zeros(row, 0);
    for (int pass = 0; pass < 2; ++pass) {
      a.dir = pass == 0 ? 1 : -1;
      a.accumulate = pass == 1;
      for (int n = 0; n < H; ++n) {
        const int y = pass == 0 ? n : H - 1 - n;
        a.cost = &cost[static_cast<std::size_t>(y) * row];
        a.intensity = &inten[static_cast<std::size_t>(y) * W];
        a.intensity_prev = n == 0 ? nullptr : &inten[static_cast<std::size_t>(y - a.dir) * W];
        if (pass == 0) {
          a.sum = sum + static_cast<std::size_t>(y) * row;
          k.mgm[0](a);
        } else {
          a.sum = sum_row;
          a.sum_in = zeros.data();
          k.mgm[1](a);
          for (int x = 0; x < W; ++x)
            for (int d = 0; d < dp; ++d) {
              const std::size_t turned = (static_cast<std::size_t>(H - 1 - y) * W + (W - 1 - x)) * dp + d;
              ASSERT_EQ(sum_row[static_cast<std::size_t>(x) * dp + d], want2_turned[turned])
                  << simd_path_name(simd) << " pass 2 at x " << x << " y " << y << " d " << d;
            }
        }
      }
      if (pass == 0)
        for (std::size_t i = 0; i < cost.size(); ++i)
          ASSERT_EQ(sum[i], want1[i]) << simd_path_name(simd) << " pass 1 at " << i / dp << " d " << i % dp;
    }
  }
}

// On a whole-pixel shift every non-border pixel gets the shift, both costs.
TEST(Mgm, IntegerShiftGivesExactDisparity) {
  const i64 w = 160, h = 96;
  const Image<std::uint8_t> left = random_texture(w, h, 17);
  for (int shift : {7, -5, 0}) {
    const Image<std::uint8_t> right = shifted(left, shift, std::uint8_t{0});
    for (SgmCost cost : {SgmCost::Census, SgmCost::AdGradient}) {
      SgmOptions o = mgm_options(-16, 15);
      o.cost = cost;
      o.subpixel = false;
      Image<float> disp(w, h);
      const SgmSummary s = sgm_match<std::uint8_t>(left.view(), right.view(), disp.view(), o);
      EXPECT_EQ(s.aggregation, SgmAggregation::Mgm);
      const auto [checked, exact] = exact_shift_pixels(disp, shift);
      EXPECT_EQ(exact, checked) << "shift " << shift << " cost " << sgm_cost_name(cost) << ": " << s.brief();
    }
  }
}

// MGM's result differs from SGM's (same penalties), and is as accurate on a
// square of another disparity.
TEST(Mgm, DiffersFromSgmButAgreesOnTheSquare) {
  const i64 w = 160, h = 100;
  const Image<std::uint8_t> left = random_texture(w, h, 31);
  Image<std::uint8_t> right = shifted(left, -4, std::uint8_t{0});
  for (i64 y = 30; y < 70; ++y)
    for (i64 x = 50; x < 110; ++x) right(x, y) = left(x + 9, y);  // D = -9 inside
  SgmOptions o = base_options(-16, 8);
  Image<float> sgm(w, h), mgm(w, h);
  sgm_match<std::uint8_t>(left.view(), right.view(), sgm.view(), o);
  o.aggregation = SgmAggregation::Mgm;
  sgm_match<std::uint8_t>(left.view(), right.view(), mgm.view(), o);
  EXPECT_NE(std::memcmp(sgm.data(), mgm.data(), sizeof(float) * w * h), 0) << "MGM gave SGM's result";
  i64 inside = 0, right_mgm = 0;
  for (i64 y = 34; y < 66; ++y)
    for (i64 x = 63; x < 105; ++x) {
      ++inside;
      right_mgm += std::abs(mgm(x, y) + 9.0f) <= 0.5f;
    }
  EXPECT_GE(double(right_mgm) / inside, 0.98);
}

TEST(Mgm, SimdPathsAreBitIdentical) {
  const i64 w = 150, h = 70;
  const Image<std::uint8_t> left = random_texture(w, h, 21);
  Image<std::uint8_t> right = shifted(left, -6, std::uint8_t{17});
  for (i64 y = 20; y < 50; ++y)
    for (i64 x = 40; x < 90; ++x) right(x, y) = left(std::min<i64>(x + 11, w - 1), y);
  int compared = 0;
  for (SimdPath simd : {SimdPath::Avx2, SimdPath::Avx512}) {
    if (!simd_path_supported(simd)) continue;
    for (SgmCost cost : {SgmCost::Census, SgmCost::AdGradient})
      // 32, 64, 96, 128 and 256 padded lanes: compiled chunk counts and the
      // general loop.
      for (auto range : {std::pair{-24, 20}, std::pair{-40, 23}, std::pair{-10, 5}, std::pair{-50, 40},
                         std::pair{-64, 63}, std::pair{-130, 125}}) {
        SgmOptions o = mgm_default_options();
        o.dmin = range.first;
        o.dmax = range.second;
        o.cost = cost;
        o.speckle_max_size = 20;
        Image<float> ref(w, h), out(w, h), ref_r(w, h), out_r(w, h);
        o.simd = SimdPath::Portable;
        sgm_match<std::uint8_t>(left.view(), right.view(), ref.view(), o, ref_r.view());
        o.simd = simd;
        const SgmSummary s = sgm_match<std::uint8_t>(left.view(), right.view(), out.view(), o, out_r.view());
        EXPECT_EQ(s.simd, simd);
        EXPECT_EQ(std::memcmp(ref.data(), out.data(), sizeof(float) * w * h), 0)
            << simd_path_name(simd) << " " << sgm_cost_name(cost) << " D " << o.disparities();
        EXPECT_EQ(std::memcmp(ref_r.data(), out_r.data(), sizeof(float) * w * h), 0)
            << "right view, " << simd_path_name(simd) << " " << sgm_cost_name(cost) << " D " << o.disparities();
        ++compared;
      }
  }
  EXPECT_GT(compared, 0) << "no SIMD path on this CPU to compare with the portable one";
}

// Views 1 to 5 pixels wide (every pixel on the row's border: the
// predecessors fall back to each other or to a fresh start) and 1 to 3 rows
// high: no reads outside the buffers, and the same result on every path.
TEST(Mgm, NarrowViewsAreBitIdentical) {
  for (i64 w : {1, 2, 3, 5})
    for (i64 h : {1, 3, 40}) {
      const Image<std::uint8_t> left = random_texture(w, h, static_cast<unsigned>(10 * w + h));
      const Image<std::uint8_t> right = random_texture(w, h, static_cast<unsigned>(10 * w + h + 1));
      for (SgmCost cost : {SgmCost::Census, SgmCost::AdGradient}) {
        SgmOptions o = mgm_options(-3, 3);
        o.cost = cost;
        Image<float> ref(w, h), ref_r(w, h);
        o.simd = SimdPath::Portable;
        sgm_match<std::uint8_t>(left.view(), right.view(), ref.view(), o, ref_r.view());
        for (SimdPath simd : {SimdPath::Avx2, SimdPath::Avx512}) {
          if (!simd_path_supported(simd)) continue;
          Image<float> out(w, h), out_r(w, h);
          o.simd = simd;
          sgm_match<std::uint8_t>(left.view(), right.view(), out.view(), o, out_r.view());
          EXPECT_EQ(std::memcmp(ref.data(), out.data(), sizeof(float) * w * h), 0) << simd_path_name(simd) << " " << w << "x" << h;
          EXPECT_EQ(std::memcmp(ref_r.data(), out_r.data(), sizeof(float) * w * h), 0)
              << "right, " << simd_path_name(simd) << " " << w << "x" << h;
        }
      }
    }
}

// The occlusion of LeftRightCheckRejectsOccludedPixels, matched with MGM's
// defaults: the hidden columns are rejected, the visible ones keep their
// disparity.
TEST(Mgm, LeftRightCheckRejectsOccludedPixels) {
  const i64 w = 200, h = 120;
  const Image<std::uint8_t> background = random_texture(w + 20, h, 7);
  const Image<std::uint8_t> foreground = random_texture(w + 20, h, 8);
  const i64 fx0 = 80, fx1 = 140, fy0 = 30, fy1 = 90;
  auto in_square = [&](i64 x, i64 y) { return x >= fx0 && x < fx1 && y >= fy0 && y < fy1; };
  Image<std::uint8_t> left(w, h), right(w, h);
  for (i64 y = 0; y < h; ++y)
    for (i64 x = 0; x < w; ++x) {
      left(x, y) = in_square(x, y) ? foreground(x, y) : background(x, y);
      right(x, y) = in_square(x + 10, y) ? foreground(x + 10, y) : background(x + 2, y);
    }
  SgmOptions o = mgm_default_options();
  o.dmin = -20;
  o.dmax = 4;
  o.speckle_max_size = 0;
  Image<float> disp(w, h);
  const SgmSummary s = sgm_match<std::uint8_t>(left.view(), right.view(), disp.view(), o);
  i64 occluded = 0, rejected = 0;
  for (i64 y = fy0 + 4; y < fy1 - 4; ++y)
    for (i64 x = fx0 - 8; x < fx0; ++x) {
      ++occluded;
      rejected += std::isnan(disp(x, y));
    }
  EXPECT_GE(double(rejected) / occluded, 0.9) << s.brief();
  i64 visible = 0, right_disp = 0;
  for (i64 y = fy0 + 4; y < fy1 - 4; ++y) {
    for (i64 x = 20; x < fx0 - 12; ++x) {
      ++visible;
      right_disp += std::abs(disp(x, y) + 2.0f) <= 0.5f;
    }
    for (i64 x = fx0 + 4; x < fx1 - 4; ++x) {
      ++visible;
      right_disp += std::abs(disp(x, y) + 10.0f) <= 0.5f;
    }
  }
  EXPECT_GE(double(right_disp) / visible, 0.99) << s.brief();
}

// MGM needs its own path buffers: sgm_scratch_bytes counts them, a scratch
// of exactly that size works and one byte less is an input error; MGM runs
// with 8 paths only.
TEST(Mgm, ScratchBytesAndOptions) {
  const i64 w = 90, h = 40;
  const Image<std::uint8_t> left = random_texture(w, h, 3);
  const Image<std::uint8_t> right = shifted(left, -3, std::uint8_t{0});
  SgmOptions o = mgm_options(-8, 7);
  const std::int64_t bytes = sgm_scratch_bytes(w, h, w, h, o);
  EXPECT_GT(bytes, sgm_scratch_bytes(w, h, w, h, base_options(-8, 7)));
  PageBuffer scratch(bytes);
  Image<float> a(w, h), b(w, h);
  sgm_match<std::uint8_t>(left.view(), right.view(), a.view(), o, {},
                          std::span<std::byte>(scratch.data(), static_cast<std::size_t>(bytes)));
  sgm_match<std::uint8_t>(left.view(), right.view(), b.view(), o);
  EXPECT_EQ(std::memcmp(a.data(), b.data(), sizeof(float) * w * h), 0);
  EXPECT_THROW(sgm_match<std::uint8_t>(left.view(), right.view(), a.view(), o, {},
                                       std::span<std::byte>(scratch.data(), static_cast<std::size_t>(bytes - 1))),
               InputError);
  for (int paths : {4, 16}) {
    o.paths = paths;
    try {
      o.validate();
      ADD_FAILURE() << paths << " paths accepted with MGM";
    } catch (const InputError& e) {
      EXPECT_EQ(std::string(e.what()), "sgm option paths = " + std::to_string(paths) + ": must be 8 with aggregation = mgm");
    }
  }
  EXPECT_EQ(parse_sgm_aggregation("mgm"), SgmAggregation::Mgm);
  EXPECT_EQ(sgm_aggregation_name(SgmAggregation::Sgm), "sgm");
  EXPECT_THROW(parse_sgm_aggregation("sgm2"), InputError);
}
}  // namespace
}  // namespace tessera::stereo
