// OpenCV's StereoSGBM wrapped in this project's conventions: the reference
// matcher that benchmarks and evaluations run side by side with sgm_match().
//
// Conventions as in sgm.hpp: D(p) = q_x - p_x in [dmin, dmax] (OpenCV's own
// disparity is x_left - x_right, i.e. -D, in 1/16 px fixed point); views in
// global coordinates; invalid = NaN.
//
// What the wrapper does for OpenCV:
//  * maps D in [dmin, dmax] to minDisparity = -dmax and numDisparities =
//    (dmax - dmin + 1) rounded up to a multiple of 16;
//  * converts u16 / f32 inputs to 8 bits (intensity_min..max -> 0..255; by
//    default the finite min and max of the left view);
//  * pads both images on the left with the margin StereoSGBM leaves invalid
//    (the first minDisparity + numDisparities columns; Debian's build does
//    not fill them), so that every pixel of the left view gets a disparity;
//  * invalidates pixels whose match falls outside the right view.
// Failure modes: bad options or views throw InputError before OpenCV runs.
// Tests: tests/stereo/sgm_middlebury_test.cpp (accuracy), matcher_tile_test.cpp
// (as a tile kernel), matcher_options_test.cpp (the options' messages).
#pragma once

#include <limits>
#include <string>

#include "tessera/core/image.hpp"

namespace tessera::stereo {

enum class OpenCvSgbmMode { HH, SGBM, ThreeWay, HH4 };
// "hh", "sgbm", "3way", "hh4"; parse throws InputError naming the choices.
std::string opencv_sgbm_mode_name(OpenCvSgbmMode m);
OpenCvSgbmMode parse_opencv_sgbm_mode(const std::string& name);

struct OpenCvSgbmOptions {
  // Disparity search range, inclusive; dmin <= dmax, |dmin|, |dmax| <= 2000.
  // In MatcherOptions::opencv, leave it at its default: the matcher's own
  // dmin/dmax (or a tile's range) is passed per call (matcher.hpp).
  int dmin = 0;
  int dmax = 63;
  OpenCvSgbmMode mode = OpenCvSgbmMode::HH;
  int block_size = 5;          // odd, 1..11
  // Penalties; 0 selects OpenCV's usual choice 8 * bs^2 and 32 * bs^2.
  int p1 = 0;
  int p2 = 0;
  int pre_filter_cap = 63;     // 1..63
  int uniqueness_ratio = 10;   // percent, 0..100
  int lr_max_diff = 1;         // pixels; negative disables
  int speckle_window = 100;    // pixels; 0 disables
  int speckle_range = 1;       // pixels
  double intensity_min = std::numeric_limits<double>::quiet_NaN();
  double intensity_max = std::numeric_limits<double>::quiet_NaN();

  // Throws InputError naming the first option out of range, its value and
  // what is allowed ("opencv-sgbm option block_size = 4: must be odd, 1..11").
  void validate() const;
};

struct OpenCvSgbmSummary {
  i64 width = 0, height = 0;
  int num_disparities = 0;  // as passed to OpenCV (multiple of 16)
  i64 margin = 0;           // columns of left padding
  i64 valid = 0;
  double seconds = 0;
  std::string brief() const;
};

// Bytes OpenCV's StereoSGBM allocates for a left view of width x height
// (its cost volume and path buffers; MODE_HH keeps full-image path rows,
// the other modes a few rows), plus the wrapper's padded copies. An estimate
// used to size tiles against a budget.
std::int64_t opencv_sgbm_bytes(i64 width, i64 height, const OpenCvSgbmOptions& options);

// T is std::uint8_t, std::uint16_t or float. disparity.rect() must lie
// inside left.rect().
template <class T>
OpenCvSgbmSummary opencv_sgbm_match(View<const T> left, View<const T> right, View<float> disparity,
                                    const OpenCvSgbmOptions& options);

}  // namespace tessera::stereo
