// The bundle adjustment of RPC biases (DESIGN.md section 5, step 3) given
// tie-point tracks: one constant image-space bias b_i per image and one world
// point X_t per track such that RPC_i(X_t) + b_i matches every observation.
// The tracks come from stereo/prepare (bundle_adjust.hpp: keypoints, tie
// points, tracks); this unit is the camera math.
//
// Method (Ceres, Levenberg-Marquardt, dense Schur on the biases): each
// observation's residual is RPC_i(X_t) + b_i - p, X_t in metres east, north
// and up of the first image's centre at the middle height, started at the
// triangulation of the track's first two views (a track whose start lies
// more than half the height range outside it is dropped). First the points
// alone by least squares with every bias at 0 (the "before" residuals). Then
// the biases free, by least squares, dropping the observations beyond
// outlier_px and solving again until a round drops almost nothing (the gross
// outliers: least squares converges in a few iterations where a robust loss
// started among many outliers crawls); then the observations beyond
// outlier_sigmas standard deviations of the residuals left (from their median
// length) are dropped too, every drop taking along the tracks it leaves with
// one view, and the rest is solved under a Cauchy loss of scale loss_px
// ("after").
//
// The gauge. Tie points see only the images' relative geometry: moving every
// world point by a vector t and every bias by J_i t (J_i the projection's
// Jacobian) leaves every residual unchanged to first order, three directions
// the data cannot fix. BiasGauge::Reference holds the reference image's bias
// at 0 (two of them) and the biases off the third, the move of the points
// along the reference's rays (a common height offset, which moves every other
// image's bias along its epipolar line): sum_i (J_i d)^T b_i = 0, d the
// reference's ray at the centre. BiasGauge::ZeroMean holds the biases off all
// three: sum_i J_i^T b_i = 0, the smallest biases the tie points allow (for
// images of similar geometry close to a zero mean). Either way the corrected
// RPCs are consistent with each other; row errors of rectified pairs do not
// depend on the gauge, and absolute positions come from the LiDAR alignment
// later (stereo/dsm/align.hpp). With the true RPCs as input the biases found
// are 0 to the tie points' noise (bundle_adjust_test.cpp).
//
// Conventions: image points (x, y) = (column, row), pixel-centre convention
// (rpc.hpp); biases in pixels, corrected RPC = apply_bias(rpc, b.x(), b.y()).
// Results do not depend on the machine's thread count (one solver thread).
// Failure modes (InputError, naming the image by names[i]): fewer than two
// images, invalid options, an image no track reaches or whose every
// observation was an outlier, every observation an outlier, a solver failure.
#pragma once

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include <map>
#include <string>
#include <vector>

#include "tessera/core/rect.hpp"
#include "tessera/geometry/rpc.hpp"

namespace tessera::geometry {

// One keypoint of a track: the image (an index into the RPCs) and where.
struct TrackObservation {
  int image = 0;
  Eigen::Vector2d p;
};
// A track: one observation per image it was seen in, by image ascending.
struct BiasTrack {
  std::vector<TrackObservation> views;
};

enum class BiasGauge { Reference, ZeroMean };
// "reference", "zero-mean"; InputError otherwise.
BiasGauge parse_bias_gauge(const std::string& name);
const char* to_string(BiasGauge g);

struct BiasAdjustmentOptions {
  double height_min = 0, height_max = 0;  // the scene's heights above the ellipsoid (required, min < max)
  double loss_px = 0.5;                   // Cauchy loss scale (> 0)
  double outlier_px = 2.0;                // residual beyond which an observation is dropped (> 0) ...
  double outlier_sigmas = 3;              // ... or beyond this many sigmas of the residuals, if smaller (>= 1)
  BiasGauge gauge = BiasGauge::Reference;
  int reference = 0;                      // the reference image's index (Reference gauge)
  int max_iterations = 50;                // Levenberg-Marquardt iterations per solve (>= 1)
  // Bytes the solver's problem may take (0: no limit). A problem beyond it
  // keeps the tracks with the most views (the fewest views go first: they
  // constrain the fewest images per byte and hold most of the outliers), and
  // every image keeps kMinTracksPerImage of its tracks where it has them.
  i64 memory_budget = 0;
  void validate(std::size_t images) const;
};

// Residual lengths |RPC_i(X) + b_i - p| of a set of observations, pixels.
struct ResidualStats {
  i64 observations = 0;
  double rms_px = 0, median_px = 0, p90_px = 0, max_px = 0;
  double mean_dx_px = 0, mean_dy_px = 0;  // signed means of the residual's components
  static ResidualStats of(const std::vector<Eigen::Vector2d>& residuals);
  nlohmann::json to_json() const;
};

struct BiasAdjustment {
  std::vector<Eigen::Vector2d> bias;                 // per image
  std::vector<ResidualStats> image_before, image_after;
  // Per pair of images (a < b): the residuals of both images' observations
  // of the tracks seen in both.
  std::map<std::pair<int, int>, ResidualStats> pair_before, pair_after;
  ResidualStats before, after;
  std::vector<i64> image_tracks;                     // per image, tracks kept that it is in
  i64 tracks = 0, observations = 0, outliers = 0;
  i64 tracks_over_budget = 0;                        // tracks left out to keep within options.memory_budget
  std::map<int, i64> tracks_by_views;                // views -> tracks
  int iterations = 0;
  double seconds = 0;
};

// What adjust_rpc_biases holds per observation at its peak (the tracks, the
// residual blocks, Jacobians, the problem's and the Schur eliminator's
// bookkeeping; the world point's share included), rounded up from the 934
// bytes measured with Ceres 2.1 on 368000 observations in tracks of 2 to 48
// views (50 images: the process's resident set 97 MiB before, 425 MiB at the
// solver's peak).
inline constexpr i64 kSolverBytesPerObservation = 1024;
inline constexpr i64 kMinTracksPerImage = 200;

// names[i] names image i in messages (its file).
BiasAdjustment adjust_rpc_biases(const std::vector<RpcModel>& rpcs, std::vector<BiasTrack> tracks,
                                 const BiasAdjustmentOptions& options, const std::vector<std::string>& names);

}  // namespace tessera::geometry
