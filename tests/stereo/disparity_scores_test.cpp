// evaluate_disparity() on hand-made maps whose scores are counted by hand:
// holes count as errors, density beside, MAE over valid pixels, the building
// mask, the opposite sign convention, an invalid floor (KITTI's 0), the same
// scores for any tiling; sizes that differ are named; the time bins.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "input_error.hpp"
#include "tessera/core/error.hpp"
#include "tessera/stereo/disparity_scores.hpp"

namespace tessera::stereo {
namespace {

constexpr float kNan = std::numeric_limits<float>::quiet_NaN();

// A 40 x 30 truth of D = 10 + x / 10 with no truth in the left 5 columns; the
// map: the truth plus 0.5 px on even rows, plus 1.5 px on rows 3 mod 6,
// plus 3 px on column 20, holes on row 7 (columns >= 5: 35 pixels).
struct Case {
  ImageRaster<float> truth{40, 30, 1}, map{40, 30, 1};
  ImageRaster<std::uint8_t> mask{40, 30, 1};
  Case() {
    for (i64 y = 0; y < 30; ++y)
      for (i64 x = 0; x < 40; ++x) {
        const float t = 10.0f + static_cast<float>(x) / 10.0f;
        truth.band(0)(x, y) = x < 5 ? kNan : t;
        float e = y % 2 == 0 ? 0.5f : (y % 6 == 3 ? 1.5f : 0.0f);
        if (x == 20) e = 3.0f;
        map.band(0)(x, y) = y == 7 ? kNan : t + e;
        mask.band(0)(x, y) = x >= 30 ? 1 : 0;  // "buildings": the right 10 columns
      }
  }
};

TEST(DisparityScores, HolesAreErrorsDensityBesideMaeOverValid) {
  Case c;
  DisparityEvalOptions o;
  o.stream.threads = 2;
  o.stream.tile_width = o.stream.tile_height = 16;
  const DisparityEvaluation e = evaluate_disparity(c.map, c.truth, &c.mask, o);
  // Evaluated: 35 columns x 30 rows. Holes: row 7 (35). Over 1 px: rows 3, 9,
  // 15, 21, 27 (1.5 px; 5 rows x 34 columns, column 20 counted below) and
  // column 20 on the 29 rows without a hole. Over 2 px: column 20 only.
  EXPECT_EQ(e.all.evaluated, 35 * 30);
  EXPECT_EQ(e.all.valid, 35 * 29);
  EXPECT_EQ(e.all.over_1, 5 * 34 + 29);
  EXPECT_EQ(e.all.over_2, 29);
  EXPECT_NEAR(e.all.bad(1), (35.0 + 5 * 34 + 29) / (35 * 30), 1e-12);
  EXPECT_NEAR(e.all.bad(2), (35.0 + 29) / (35 * 30), 1e-12);
  EXPECT_NEAR(e.all.density(), 29.0 / 30.0, 1e-12);
  // MAE: even rows (15, none a hole) 0.5 on 34 columns, 5 rows 1.5 on 34 columns, column 20: 3 on 29 rows.
  EXPECT_NEAR(e.all.mae(), (15 * 34 * 0.5 + 5 * 34 * 1.5 + 29 * 3.0) / (35 * 29), 1e-6);
  // Inside the mask: the right 10 columns (column 20 is outside).
  EXPECT_TRUE(e.has_mask);
  EXPECT_EQ(e.buildings.evaluated, 10 * 30);
  EXPECT_EQ(e.buildings.valid, 10 * 29);
  EXPECT_EQ(e.buildings.over_1, 5 * 10);
  EXPECT_EQ(e.buildings.over_2, 0);

  // Any tiling gives the same scores.
  o.stream.tile_width = o.stream.tile_height = 500;
  const DisparityEvaluation whole = evaluate_disparity(c.map, c.truth, &c.mask, o);
  EXPECT_EQ(whole.all.over_1, e.all.over_1);
  EXPECT_EQ(whole.all.sum_abs, e.all.sum_abs);
  const nlohmann::json j = e.to_json();
  EXPECT_NEAR(j["all"]["bad1"].get<double>(), e.all.bad(1), 1e-12);
  EXPECT_TRUE(j.contains("buildings"));
}

TEST(DisparityScores, OppositeSignAndAnInvalidFloor) {
  Case c;
  // The map stored as x_ref - x_sec, with 0 for its holes (a KITTI PNG's convention).
  ImageRaster<float> flipped(40, 30, 1);
  for (i64 y = 0; y < 30; ++y)
    for (i64 x = 0; x < 40; ++x) {
      const float v = c.map.band(0)(x, y);
      flipped.band(0)(x, y) = std::isnan(v) ? 0.0f : -v;
    }
  DisparityEvalOptions o;
  o.sign = -1;
  const DisparityEvaluation no_floor = evaluate_disparity(flipped, c.truth, nullptr, o);
  EXPECT_EQ(no_floor.all.valid, 35 * 30);  // the 0s read as disparities (-0 against ~12)
  EXPECT_FALSE(no_floor.has_mask);
  // Negated, a hole's 0 sits at 0: with the floor at 0 it is a hole again.
  ImageRaster<float> kitti(40, 30, 1);
  for (i64 y = 0; y < 30; ++y)
    for (i64 x = 0; x < 40; ++x) kitti.band(0)(x, y) = -flipped.band(0)(x, y);
  o.sign = 1;
  o.invalid_at_or_below = 0.0;
  const DisparityEvaluation floored = evaluate_disparity(kitti, c.truth, nullptr, o);
  EXPECT_EQ(floored.all.valid, 35 * 29);
  EXPECT_EQ(floored.all.over_1, 5 * 34 + 29);
}

TEST(DisparityScores, SizesThatDifferAreNamed) {
  ImageRaster<float> a(10, 10, 1), b(11, 10, 1);
  const std::string e = testing::input_error([&] { evaluate_disparity(a, b, nullptr, {}); });
  EXPECT_NE(e.find("10 x 10"), std::string::npos) << e;
  EXPECT_NE(e.find("11 x 10"), std::string::npos) << e;
}

TEST(DisparityScores, TimeDifferenceBins) {
  EXPECT_STREQ(time_difference_bin(0), "<25");
  EXPECT_STREQ(time_difference_bin(24.9), "<25");
  EXPECT_STREQ(time_difference_bin(25), "25-100");
  EXPECT_STREQ(time_difference_bin(-120), "100-250");
  EXPECT_STREQ(time_difference_bin(250), ">250");
}

}  // namespace
}  // namespace tessera::stereo
