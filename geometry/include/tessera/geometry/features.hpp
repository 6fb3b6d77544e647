// SIFT keypoints and matches between two image windows (OpenCV's cv::SIFT),
// for tile rectification (affine.hpp) and tie points (bundle adjustment).
//
// Pipeline of match_sift():
//  1. each window is stretched to 8 bits between two percentiles of its valid
//     pixels (SIFT in OpenCV needs CV_8U); NaN pixels are masked out;
//  2. SIFT keypoints are detected, sorted by a total order (response, then
//     position, size, angle) and capped at max_keypoints: the strongest are
//     kept, and the result does not depend on thread scheduling;
//  3. descriptors are matched both ways; a match is kept if it passes Lowe's
//     ratio test and (cross_check) is the mutual best. SiftMatcher::OnePass
//     (default) compares every pair once, serving both directions: the same
//     matches as OpenCV's brute force (up to float rounding of the
//     distances). SiftMatcher::EpipolarBand, with a prior epipolar model
//     (e.g. the affine F of the RPCs; prior_threshold_px, loose because of
//     RPC biases), compares only pairs within prior_threshold_px of its
//     epipolar lines: nearest and second nearest are taken inside the band,
//     so the ratio test passes more often (more, slightly weaker matches);
//  4. matches far from the prior are dropped (none remain with the band
//     search); then RANSAC fits an affine F to the rest and keeps its inliers.
// SiftMatcher::OpenCvBruteForce is the reference matcher (cv::BFMatcher both
// ways over all pairs, then the prior filter). On two
// 600 x 600 windows of the real pair with 2000 keypoints each and a 30 px
// prior the band search matched in 0.27 s against 0.87 s (the one-pass brute
// force without a prior 0.55 s against 0.90 s), finding 690 of the 691
// brute-force matches plus 84 more (features_test.cpp). SIFT detection itself
// (about 0.2 s CPU per window) is unchanged. Tile rectification keeps the
// default: with the band search its row error moved from 0.01286 to 0.01292 px
// on rectify_test's synthetic pair, a change the rectification owner decides.
// The same inputs always give the same matches (deterministic RANSAC seed).
//
// Conventions: windows are views in global (chip) coordinates; keypoints and
// matches are in those coordinates, (x, y) = (column, row), centre of the
// top-left pixel at (0, 0) (OpenCV's keypoint convention too).
// Failure modes: invalid options or empty windows throw InputError; too few
// matches for RANSAC are not an error: the summary says how many were found
// and `ransac_ran` is false.
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <optional>
#include <vector>

#include "tessera/core/image.hpp"
#include "tessera/geometry/affine.hpp"

namespace tessera::geometry {

struct SiftOptions {
  int max_keypoints = 4000;          // per window, strongest kept (>= 1)
  int octave_layers = 3;             // OpenCV default
  double contrast_threshold = 0.02;  // lower than OpenCV's 0.04: satellite tiles are low contrast
  double edge_threshold = 10;        // OpenCV default
  double sigma = 1.6;                // OpenCV default
  double stretch_low_percentile = 0.5;   // 8-bit stretch of valid pixels
  double stretch_high_percentile = 99.5;
  void validate() const;
};

struct Keypoint {
  Eigen::Vector2d p;  // global coordinates
  float size = 0, angle = 0, response = 0;
  int octave = 0;
};

struct KeypointSet {
  std::vector<Keypoint> keypoints;
  // 128 bytes per keypoint, row-major: OpenCV's SIFT descriptor, whose
  // values are integers in [0, 255] (it rounds them), held exactly.
  std::vector<std::uint8_t> descriptors;
};

// Detects SIFT keypoints (and descriptors) in one window.
KeypointSet detect_sift(View<const float> window, const SiftOptions& options = {});

// The memory detect_sift holds at its peak for a window of width x height
// pixels, to declare in a memory budget. OpenCV's SIFT doubles the image
// first, then keeps octave_layers + 3 Gaussian and octave_layers + 2
// difference-of-Gaussian float images per octave, each octave a quarter of
// the one before: (2 L + 5) x 4 x 4/3 floats per window pixel, plus the
// doubling's temporaries, our 8-bit copy and mask, every raw keypoint it
// finds (bounded here by one per 16 pixels, far above what textured tiles
// give) and the descriptors of the kept ones.
std::int64_t sift_detect_bytes(i64 width, i64 height, const SiftOptions& options = {});

enum class SiftMatcher {
  OnePass,           // every pair compared once for both directions (default; same matches as the reference)
  EpipolarBand,      // only pairs inside the prior's epipolar band (one-pass without a prior)
  OpenCvBruteForce,  // cv::BFMatcher both ways, then the prior filter (reference)
};

struct SiftMatchOptions {
  SiftOptions sift;
  SiftMatcher matcher = SiftMatcher::OnePass;
  double ratio = 0.8;                // Lowe's ratio test (0, 1]
  bool cross_check = true;           // keep mutual best matches only
  std::optional<Eigen::Matrix3d> prior_F;  // epipolar prior, x2^T F x1 = 0
  double prior_threshold_px = 20.0;  // distance to the prior's epipolar lines
  bool ransac = true;                // fit an affine F and keep its inliers
  AffineFundamentalOptions ransac_options{};  // threshold 1 px by default
  void validate() const;
};

struct SiftMatchSummary {
  std::vector<Match> matches;        // the final matches
  i64 keypoints1 = 0, keypoints2 = 0;
  i64 ratio_matches = 0;             // after the ratio test (and cross check)
  i64 prior_matches = 0;             // after the prior epipolar filter (= ratio_matches with the band search)
  bool ransac_ran = false;
  Eigen::Matrix3d F = Eigen::Matrix3d::Zero();  // the RANSAC model if it ran
  double rms_epipolar_px = 0;        // of the final matches under F
  double seconds = 0;                // all of match_sift
  double detect_seconds = 0;         // of which SIFT detection and descriptors
  double match_seconds = 0;          // and descriptor matching (ratio test, cross check)
};

// Step 3 of match_sift on keypoints already detected (each image's once, for
// all the pairs it is in): the matches that pass the ratio test (and the
// cross check; inside the prior's band with SiftMatcher::EpipolarBand), as
// indices into k1 and k2, in k1's order. No prior filter and no RANSAC: the
// caller fits its own model. Fewer than two keypoints on a side: no match.
struct KeypointMatch {
  int i1 = -1, i2 = -1;
};
std::vector<KeypointMatch> match_keypoints(const KeypointSet& k1, const KeypointSet& k2, const SiftMatchOptions& options);

SiftMatchSummary match_sift(View<const float> window1, View<const float> window2,
                            const SiftMatchOptions& options = {});
// Steps 3 and 4 of match_sift on keypoints already detected (keypoint_grid.hpp):
// the ratio test, the prior filter and RANSAC; detect_seconds is 0.
SiftMatchSummary match_keypoint_sets(const KeypointSet& k1, const KeypointSet& k2, const SiftMatchOptions& options);
// The same for match_sift on two windows: one detection at a time, then
// both kept sets and the matching.
std::int64_t sift_match_bytes(const Rect& window1, const Rect& window2, const SiftMatchOptions& options = {});
// The same for match_keypoint_sets on two sets of at most max_keypoints.
std::int64_t keypoint_match_bytes(const SiftMatchOptions& options = {});

}  // namespace tessera::geometry
