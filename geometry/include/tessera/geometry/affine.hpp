// Affine cameras and the epipolar geometry of affine pairs: the pieces of
// tile rectification (de Franchis et al. 2014, DESIGN.md section 5 step 5).
//
//  * affine_approximation(): the first-order Taylor expansion of an RPC at a
//    world point, expressed in a local ENU frame (local_frame.hpp) centred at
//    that point: x = A * (E, N, U) + b, as a 3x4 homogeneous camera
//    P = [A b; 0 0 0 1]. affine_approximation_error() reports how far it is
//    from the RPC over an image window and height range.
//  * affine_fundamental_matrix(): F of two affine cameras sharing a world
//    frame, x2^T F x1 = 0, of the affine form [0 0 a; 0 0 b; c d e].
//  * estimate_affine_fundamental(): the same from matches, by RANSAC on the
//    4-parameter linear model with a total-least-squares refit on inliers.
//  * rectifying_similarities(): similarities S1, S2 (3x3, rotation + scale +
//    translation) such that for every pair x1 <-> x2 with x2^T F x1 = 0, the
//    rectified points S1 x1 and S2 x2 have the same row. The reference keeps
//    its scale; the secondary is scaled so that rows agree.
//  * refine_vertical_alignment(): from matches, the vertical shear and
//    translation (y' = y + s x + t) of the rectified secondary that removes
//    the residual row offsets left by the affine approximation (robust refit).
//  * disparity_range(): a robust real-valued [min, max] of D = x2 - x1 over
//    rectified matches: outliers by the median absolute deviation, then a
//    margin. One wild match does not widen the range. The integer search
//    range over it is DisparityRange::covering(min, max)
//    (disparity_range.hpp).
//
// Conventions: image points (x, y) = (column, row), centre of the top-left
// pixel at (0, 0) (the RPC convention of rpc.hpp); disparity D = q_x - p_x in
// the rectified pair, p in the reference (image 1), q in the secondary.
// Failure modes: degenerate input (F not of affine rank-2 form, too few
// matches, invalid options) throws tessera::InputError saying what is needed.
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "tessera/core/rect.hpp"
#include "tessera/geometry/local_frame.hpp"
#include "tessera/geometry/rpc.hpp"

namespace tessera::geometry {

struct AffineCamera {
  Eigen::Matrix<double, 3, 4> P = Eigen::Matrix<double, 3, 4>::Zero();  // last row 0 0 0 1
  LocalFrame frame;  // the world frame P acts on

  Eigen::Vector2d project_enu(const Eigen::Vector3d& enu) const {
    return P.topLeftCorner<2, 3>() * enu + P.topRightCorner<2, 1>();
  }
  Eigen::Vector2d project(double lon, double lat, double h) const { return project_enu(frame.to_enu(lon, lat, h)); }
};

// The RPC's first-order Taylor expansion at (lon, lat, h), in the ENU frame
// centred at that point (or in `frame` when given, e.g. to share one frame
// between the two cameras of a pair; the expansion point stays (lon, lat, h)).
AffineCamera affine_approximation(const RpcModel& rpc, double lon, double lat, double h);
AffineCamera affine_approximation(const RpcModel& rpc, double lon, double lat, double h, const LocalFrame& frame);

struct AffineErrorOptions {
  int grid = 11;                 // samples per side of the window (>= 2)
  int height_samples = 3;        // heights in [h_min, h_max] (>= 1)
  void validate() const;
};
struct AffineApproximationError {
  double max_px = 0;             // max |affine - rpc| over the samples
  double mean_px = 0;
  i64 samples = 0;
};
// Compares the affine camera with the RPC at world points obtained by
// localizing a grid over `window` (image pixels) at heights in [h_min, h_max].
AffineApproximationError affine_approximation_error(const RpcModel& rpc, const AffineCamera& camera,
                                                    const Rect& window, double h_min, double h_max,
                                                    const AffineErrorOptions& options = {});

// F with x2^T F x1 = 0 for two affine cameras in the same world frame.
// Normalised to unit Frobenius norm. Throws InputError if the cameras are
// degenerate (parallel viewing directions give F = 0).
Eigen::Matrix3d affine_fundamental_matrix(const AffineCamera& camera1, const AffineCamera& camera2);

// A match between image 1 and image 2 (pixel-centre coordinates).
struct Match {
  Eigen::Vector2d p1;
  Eigen::Vector2d p2;
};

struct AffineFundamentalOptions {
  double inlier_threshold_px = 1.0;  // symmetric epipolar distance for inliers
  int iterations = 1000;             // RANSAC trials
  std::uint64_t seed = 42;           // fixed seed: deterministic results
  void validate() const;
};
struct AffineFundamentalSummary {
  Eigen::Matrix3d F = Eigen::Matrix3d::Zero();
  std::vector<bool> inliers;
  i64 inlier_count = 0;
  double rms_epipolar_px = 0;        // over inliers
};
// Affine F from matches (>= 4 needed) by RANSAC and a total least squares refit.
AffineFundamentalSummary estimate_affine_fundamental(std::span<const Match> matches,
                                                     const AffineFundamentalOptions& options = {});

// Distances (pixels) of p1 to the epipolar line of p2 in image 1 and of p2 to
// the line of p1 in image 2, averaged.
double epipolar_distance(const Eigen::Matrix3d& F, const Match& m);

struct RectifyingSimilarities {
  Eigen::Matrix3d S1 = Eigen::Matrix3d::Identity();  // image 1 -> rectified 1
  Eigen::Matrix3d S2 = Eigen::Matrix3d::Identity();  // image 2 -> rectified 2
};
// Similarities making the epipolar lines of an affine F horizontal and
// aligned. The rectified x axes run along the original x as far as the
// geometry allows (no mirror). Throws InputError if F is not affine.
RectifyingSimilarities rectifying_similarities(const Eigen::Matrix3d& F);

// Applies a 3x3 homography to a point.
Eigen::Vector2d apply_homography(const Eigen::Matrix3d& H, const Eigen::Vector2d& p);

struct VerticalAlignmentOptions {
  double outlier_sigmas = 4.0;   // reject |residual - median| > this * 1.4826 MAD
  double min_sigma_px = 0.05;    // floor for the robust sigma
  int rounds = 3;                // refit rounds
  // The width (px of x2) the correction is applied over, e.g. the tile's;
  // 0: any fitted shear is kept. Matches in a narrow band of columns fix the
  // rows there but not the shear: when the shear's standard error, carried
  // half this width from the matches, exceeds max_shear_error_px, the
  // translation is fitted alone (the affine similarities leave no shear the
  // RPCs predict, so 0 is the prior).
  double span_px = 0;
  double max_shear_error_px = 0.1;
  void validate() const;
};
struct VerticalAlignmentSummary {
  double shear = 0, translation = 0;  // y2' = y2 + shear * x2 + translation
  bool shear_dropped = false;         // the matches did not fix a shear over span_px
  i64 inliers = 0;
  double rms_before_px = 0;           // rms row error of inliers before
  double rms_after_px = 0;            // and after the correction
};
// Fits the correction on rectified matches (p1 in rectified 1, p2 in rectified
// 2): minimizes sum (y1 - (y2 + s x2 + t))^2 over robust inliers. Needs >= 2
// matches. The correction as a matrix is vertical_correction(summary).
VerticalAlignmentSummary refine_vertical_alignment(std::span<const Match> rectified_matches,
                                                   const VerticalAlignmentOptions& options = {});
Eigen::Matrix3d vertical_correction(const VerticalAlignmentSummary& s);

struct DisparityRangeOptions {
  double outlier_sigmas = 5.0;   // reject |D - median| > this * 1.4826 MAD
  double min_sigma_px = 1.0;     // floor for the robust sigma (all-equal D)
  double margin_px = 4.0;        // added on each side of the inlier range
  double margin_fraction = 0.2;  // plus this fraction of the inlier span
  void validate() const;
};
struct DisparityRangeSummary {
  double min = 0, max = 0;  // the range, margins included (real-valued)
  i64 inliers = 0, outliers = 0;
};
// Robust disparity range of rectified matches (D = p2.x - p1.x). Needs >= 1 match.
DisparityRangeSummary disparity_range(std::span<const Match> rectified_matches,
                                      const DisparityRangeOptions& options = {});

}  // namespace tessera::geometry
