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
//     ratio test and (cross_check) is the mutual best;
//  4. optionally, matches far from a prior epipolar model (e.g. the affine F
//     of the RPCs, prior_threshold_px, loose because of RPC biases) are
//     dropped; then RANSAC fits an affine F to the rest and keeps its inliers.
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
  std::vector<float> descriptors;  // 128 floats per keypoint, row-major
};

// Detects SIFT keypoints (and descriptors) in one window.
KeypointSet detect_sift(View<const float> window, const SiftOptions& options = {});

struct SiftMatchOptions {
  SiftOptions sift;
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
  i64 prior_matches = 0;             // after the prior epipolar filter
  bool ransac_ran = false;
  Eigen::Matrix3d F = Eigen::Matrix3d::Zero();  // the RANSAC model if it ran
  double rms_epipolar_px = 0;        // of the final matches under F
  double seconds = 0;
};

SiftMatchSummary match_sift(View<const float> window1, View<const float> window2,
                            const SiftMatchOptions& options = {});

}  // namespace tessera::geometry
