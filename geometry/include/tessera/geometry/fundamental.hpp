// The projective fundamental matrix from matches: x2^T F x1 = 0 for a general
// (rank-2, 7 degrees of freedom) F, estimated robustly by OpenCV's USAC
// (MSAC scoring, 7-point minimal samples, local optimisation, a final
// least-squares polish on the inliers) with a fixed random seed and no
// parallel sampling, so the same matches always give the same F and mask.
//
// When to use which F: a pair of affine (or affinely approximated RPC)
// cameras has an affine F (affine.hpp, 4 degrees of freedom, what tile
// rectification needs); estimate_fundamental() is for everything else: a
// window large enough that the perspective/pushbroom curvature shows, tie
// points between images whose RPCs are not trusted, or checking the affine
// model (compare the residuals of the two). fundamental_test.cpp checks it on
// two synthetic perspective cameras (outliers rejected, inlier epipolar
// distances under the threshold, agreement with the true F) and on points
// projected through the real Pleiades RPCs.
//
// Conventions: image points (x, y) = (column, row), pixel-centre convention
// (rpc.hpp). F is normalised to unit Frobenius norm with its largest-magnitude
// entry positive (one representative per model). Inliers are decided with
// epipolar_distance() (affine.hpp: the mean of the two point-to-epipolar-line
// distances) against inlier_threshold_px, on the returned F, whatever metric
// the sampler used internally.
// Failure modes: fewer than 8 matches, non-finite coordinates or invalid
// options throw InputError; so does a degenerate configuration for which no
// model with at least 8 inliers exists (e.g. all points on one line).
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <span>
#include <vector>

#include "tessera/geometry/affine.hpp"

namespace tessera::geometry {

struct FundamentalOptions {
  double inlier_threshold_px = 1.0;  // epipolar_distance() of an inlier (> 0)
  double confidence = 0.999;         // RANSAC stopping confidence, in (0, 1)
  int max_iterations = 10000;        // RANSAC trials at most (>= 1)
  int seed = 42;                     // fixed seed: deterministic results
  void validate() const;
};

struct FundamentalSummary {
  Eigen::Matrix3d F = Eigen::Matrix3d::Zero();  // unit Frobenius norm, rank 2
  std::vector<bool> inliers;                    // one per match
  i64 inlier_count = 0;
  double rms_epipolar_px = 0;                   // of epipolar_distance() over inliers
  double max_epipolar_px = 0;                   // largest over inliers (<= the threshold)
};

// Projective F from matches by USAC (see above). Needs >= 8 matches.
FundamentalSummary estimate_fundamental(std::span<const Match> matches, const FundamentalOptions& options = {});

}  // namespace tessera::geometry
