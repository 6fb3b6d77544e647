// Middlebury stereo pairs with their ground truth, read into this project's
// conventions, and the figures a matcher is judged by on them (the scoring
// is disparity_scores.hpp's; this unit only prepares the pixels).
//
// Two layouts of a pair's folder are recognised:
//  * 2003 (as CNES's Pandora ships Cones): left.png, right.png, disp_left.tif
//    (float32 disparity in pixels, 0 = unknown) and occlusion.png (nonzero
//    where the left pixel is visible in the right image);
//  * 2006 (Scharstein and Pal 2007; half size): view1.png (left), view5.png
//    (right), disp1.png (8-bit disparity in half pixels, 0 = unknown); no
//    occlusion mask ships: a pixel is evaluated when its truth is known, it
//    is visible in the right image by its own truth (visible_in_right) and
//    its true match x - d lies inside the right image.
// Middlebury stores d >= 0 with x_right = x_left - d; the truth here is D =
// q_x - p_x = -d (DESIGN.md section 3), NaN where a pixel is not evaluated
// (unknown, occluded, or its match outside the right image), so that
// evaluate_disparity() counts exactly the pixels where a match can exist.
// Colour images are converted to grey (OpenCV's BGR -> grey weights).
//
// The disparity range a matcher should search: D in [-R, 0], R the largest
// true d rounded up to a multiple of 64 (Cones: 64; the 2006 pairs: 128).
//
// Failure modes: a folder that holds neither layout, an unreadable file, or
// images of different sizes throw InputError naming the folder or file.
// Tests: tests/stereo/sgm_middlebury_test.cpp (every pair of tests/data);
// benchmarks/middlebury_eval.cpp reads the shared data folder with it.
#pragma once

#include <cstdint>
#include <filesystem>
#include <span>
#include <string>
#include <vector>

#include "tessera/core/image.hpp"

namespace tessera::stereo {

struct MiddleburyPair {
  std::string name;          // the folder's name ("Reindeer", "middlebury-cones")
  std::string layout;        // "2003" or "2006"
  Image<std::uint8_t> left;  // grey
  Image<std::uint8_t> right;
  Image<float> truth;        // D = -d, NaN where not evaluated
  int dmin = 0, dmax = 0;    // the search range: [-R, 0]
  i64 evaluated() const;     // pixels with a finite truth
};

MiddleburyPair read_middlebury_pair(const std::filesystem::path& dir);

// Visibility in the right image from the left view's truth alone (D = q_x -
// p_x, NaN unknown): pixel x of a row lands at x_r = x + D; it is hidden
// (0) when a known pixel further right (x' > x) lands left of it by more
// than `tolerance` px (x'_r < x_r - tolerance): that pixel lies in front and
// covers it. Unknown pixels are left 1. On Cones, whose mask ships, it
// agrees with the shipped mask on 97 % of the pixels with a known truth and
// finds 85 % of its occluded pixels (sgm_middlebury_test.cpp); a larger
// tolerance finds fewer.
Image<std::uint8_t> visible_in_right(View<const float> truth, double tolerance = 0.0);

// The sub-pixel figure of several matchers on one pair: over the pixels
// where every map of `maps` (same rect as `truth`) has a disparity within
// `within` px of the truth, the median |D - D_truth| of each map (one per
// map, in order), and how many such pixels there are. Comparing medians on
// common pixels keeps a sparser matcher from looking more accurate by
// dropping hard pixels.
struct CommonSubpixelErrors {
  i64 pixels = 0;
  std::vector<double> median_abs;
};
CommonSubpixelErrors common_subpixel_errors(std::span<const View<const float>> maps, View<const float> truth,
                                            double within = 1.0);

}  // namespace tessera::stereo
