// The steps of sgm_match() (sgm.cpp) that have logic of their own apart from
// the buffers they fill, declared here so that tests/stereo/sgm_test.cpp can
// check each one in isolation. Internal to tessera::stereo: not installed,
// not part of the API (see sgm.hpp for the method and its conventions).
#pragma once

#include <cstddef>
#include <cstdint>

#include "sgm_simd.hpp"
#include "tessera/core/image.hpp"
#include "tessera/core/rect.hpp"
#include "tessera/stereo/sgm.hpp"

namespace tessera::stereo::detail {

// The intensities that normalization maps to 0 and 255 (the AD cost and the
// adaptation of P2 see normalized intensities).
struct IntensityRange {
  double lo = 0;
  double hi = 1;
};

// options.intensity_min / max when set. Otherwise the finite min and max of
// the left view (NaN and +-inf are not intensities); when they do not make a
// range (a constant view) [min, min + 1], and [0, 1] when the view holds no
// finite value. T is std::uint8_t, std::uint16_t or float.
template <class T>
IntensityRange intensity_range(View<const T> left, const SgmOptions& options);

// P2 by the absolute difference dI (0..255) of the normalized intensities of
// consecutive path pixels: max(P1, lround(P2 g / (g + dI))), g =
// p2_gradient_scale; P2 for every dI when g = 0.
struct P2Table {
  std::uint16_t p2[256];
};
P2Table p2_table(const SgmOptions& options);

// Which indices i = x + d (0 <= i < row_len) of one left row have a right
// pixel: index i looks at global (first_rx + i, row), first_rx = the left
// view's x0 + dmin. Those are begin <= i < end, and index begin is element
// `offset` of the right view's row-major pixel arrays (right.width per row).
// begin = end = offset = 0 when no index has one (the row lies above or below
// the right view, or the right view lies left or right of every match), so
// that reading row_len entries from `offset` stays inside those arrays.
struct RightSpan {
  int begin = 0;
  int end = 0;
  std::size_t offset = 0;
};
RightSpan right_span(i64 row, i64 first_rx, int row_len, const Rect& right);

// Bytes of cv::filterSpeckles' work buffer for a width x height image.
std::size_t speckle_buffer_bytes(i64 width, i64 height);

// Step 6: sets to NaN every disparity of `disparity` (width x height, row
// major) that lies in a region of at most max_size pixels (4-neighbours,
// steps of at most max_diff between neighbours; NaN pixels belong to no
// region), and returns how many it set. The regions are found by
// cv::filterSpeckles on 16 * D rounded to short (to_fixed_point); `fixed`
// (width * height) and `buffer` (speckle_buffer_bytes) are its scratch.
// max_size >= 1.
i64 remove_speckles(float* disparity, int width, int height, int max_size, double max_diff,
                    FixedPointFn to_fixed_point, short* fixed, std::uint8_t* buffer);

// Step 5 (median_filter): replaces every disparity of `disparity` (width x height, row
// major) by the median of the valid (not NaN) values of its 3 x 3
// neighbourhood (clipped at the edges), the mean of the two middle ones
// for an even count, when more than half of the neighbourhood's pixels are
// valid, and by NaN otherwise; `scratch` holds median_scratch_floats(width)
// floats.
// Returns how many holes it filled and how many disparities it removed.
struct MedianCounts {
  i64 filled = 0, removed = 0;
};
std::size_t median_scratch_floats(i64 width);
MedianCounts median_filter_3x3(float* disparity, int width, int height, float* scratch);

// Writes the right-view disparities over out.rect(): D_R of the right pixel
// (x, y) is entry i = x - first_rx of row y - left.y of `rows` (row_len
// entries per left row, indexed as RightSpan's i), NaN where y is not a row
// of `left` or i falls outside 0..row_len - 1.
void write_right_disparity(const float* rows, const Rect& left, i64 first_rx, int row_len, View<float> out);

}  // namespace tessera::stereo::detail
