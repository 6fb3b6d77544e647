// DisparityRange: an inclusive range of integer disparities, the one type for
// the search range of a stereo matcher (a tile's range in stereo/matcher.hpp,
// the cells of stereo::DisparityRangeGrid; stereo uses it as
// stereo::DisparityRange).
//
// Conventions (DESIGN.md section 3): disparity D(p) = q_x - p_x in the
// rectified pair, p in the reference, q its match in the secondary, same
// row. The range holds every d with min <= d <= max; it is empty when
// min > max (the default {0, -1} is empty: "no information").
// Real-valued estimates (geometry::disparity_range() in affine.hpp, the
// rectification plan's per-tile bounds) become a search range through
// covering(): the smallest integer range that holds them.
// Failure modes: covering() throws InputError for bounds that are not
// finite, out of order or beyond the int range.
// Tests: tests/geometry/disparity_range_test.cpp; the grid's use of it in
// tests/stereo/matcher_ranges_test.cpp.
#pragma once

#include <algorithm>
#include <cmath>
#include <limits>

#include "tessera/core/error.hpp"

namespace tessera::geometry {

struct DisparityRange {
  int min = 0;
  int max = -1;

  bool empty() const { return min > max; }
  int width() const { return empty() ? 0 : max - min + 1; }
  // The smallest range holding both (an empty operand adds nothing).
  DisparityRange unite(const DisparityRange& o) const {
    if (o.empty()) return *this;
    if (empty()) return o;
    return DisparityRange{std::min(min, o.min), std::max(max, o.max)};
  }
  DisparityRange widened(int margin) const { return empty() ? *this : DisparityRange{min - margin, max + margin}; }
  bool operator==(const DisparityRange&) const = default;

  // The smallest integer range holding the real interval [lo, hi]:
  // {floor(lo), ceil(hi)}.
  static DisparityRange covering(double lo, double hi) {
    constexpr int kLow = std::numeric_limits<int>::min(), kHigh = std::numeric_limits<int>::max();
    if (!(std::isfinite(lo) && std::isfinite(hi) && lo <= hi && std::floor(lo) >= double(kLow) &&
          std::ceil(hi) <= double(kHigh)))
      fail_input("disparity range [", lo, ", ", hi, "]: the bounds must be finite, with min <= max, within [", kLow,
                 ", ", kHigh, "]");
    return DisparityRange{static_cast<int>(std::floor(lo)), static_cast<int>(std::ceil(hi))};
  }
};

}  // namespace tessera::geometry
