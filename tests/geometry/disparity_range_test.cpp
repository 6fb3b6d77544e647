// DisparityRange (disparity_range.hpp): inclusive integer ranges, their union
// and margins, and covering() of a real-valued estimate.
#include "tessera/geometry/disparity_range.hpp"

#include <gtest/gtest.h>

#include <limits>

namespace tessera::geometry {

TEST(DisparityRange, InclusiveBoundsAndEmptiness) {
  EXPECT_TRUE(DisparityRange{}.empty());
  EXPECT_EQ(DisparityRange{}.width(), 0);
  EXPECT_EQ((DisparityRange{-3, -3}.width()), 1);
  EXPECT_EQ((DisparityRange{-3, 4}.width()), 8);
  EXPECT_TRUE((DisparityRange{2, 1}.empty()));
}

TEST(DisparityRange, UniteAndWidenIgnoreEmptyRanges) {
  const DisparityRange a{-5, 0}, b{3, 4}, none{};
  EXPECT_EQ(a.unite(b), (DisparityRange{-5, 4}));
  EXPECT_EQ(b.unite(a), (DisparityRange{-5, 4}));
  EXPECT_EQ(a.unite(none), a);
  EXPECT_EQ(none.unite(a), a);
  EXPECT_TRUE(none.unite(none).empty());
  EXPECT_EQ(a.widened(2), (DisparityRange{-7, 2}));
  EXPECT_TRUE(none.widened(2).empty()) << "a margin must not turn 'no information' into a range";
}

TEST(DisparityRange, CoveringIsTheSmallestIntegerRangeHoldingTheInterval) {
  EXPECT_EQ(DisparityRange::covering(-10.4, -5.5), (DisparityRange{-11, -5}));
  EXPECT_EQ(DisparityRange::covering(5.2, 9.9), (DisparityRange{5, 10}));
  EXPECT_EQ(DisparityRange::covering(3.0, 7.0), (DisparityRange{3, 7})) << "integer bounds stay";
  EXPECT_EQ(DisparityRange::covering(-0.5, -0.5), (DisparityRange{-1, 0}));
  EXPECT_EQ(DisparityRange::covering(-0.0, 0.0), (DisparityRange{0, 0}));
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  EXPECT_THROW(DisparityRange::covering(nan, 1), InputError);
  EXPECT_THROW(DisparityRange::covering(0, inf), InputError);
  EXPECT_THROW(DisparityRange::covering(2, 1), InputError);
  EXPECT_THROW(DisparityRange::covering(0, 3e9), InputError);
  EXPECT_THROW(DisparityRange::covering(-3e9, 0), InputError);
}

}  // namespace tessera::geometry
