// Bundle adjustment of RPC biases (DESIGN.md section 5, step 3): one
// constant image-space bias (dx, dy) per image, found from tie points
// between every pair of images whose views overlap, so that the corrected
// RPCs, RPC(X) + (dx, dy), agree with each other to a fraction of a pixel.
//
// Method:
//  1. Keypoints: each image's keypoint grid (geometry/keypoint_grid.hpp:
//     square windows, SIFT keypoints with descriptors in each), once per
//     image for every pair it is in, detected here or read from its file.
//     Every image's keypoints are held until the tracks are made: at most
//     half the memory budget, so a large AOI keeps fewer (the strongest) per
//     window (result.keypoints_per_window).
//  2. Tie points: for every pair (a, b) and every window of a, the RPCs
//     predict where the window lands in b over the height range; the
//     keypoints of b there are matched to the window's by the ratio test
//     inside the epipolar band of the RPCs' affine approximation at the
//     window's centre (prior_threshold_px wide: it must cover the biases),
//     and RANSAC on an affine fundamental matrix keeps the consistent ones.
//  3. Tracks: the tie points join keypoints into tracks (union-find) batch by
//     batch as they are found (they are not held); a track that holds two
//     keypoints of one image is dropped; every track has keypoints in 2 or
//     more images.
//  4. The biases: geometry::adjust_rpc_biases (geometry/bias_adjustment.hpp,
//     Ceres), which also says what the gauge is and how outliers go. The
//     keypoints are freed first, and the solver's problem is held within the
//     whole memory budget (a larger one keeps the tracks with the most views:
//     result.tracks_over_budget says how many were left out).
//
// Conventions: image points (x, y) = (column, row), pixel-centre convention
// (rpc.hpp); biases in pixels, corrected RPC = geometry::apply_bias(rpc, dx, dy).
// Failure modes (InputError naming the image or option): fewer than two
// images, invalid options, an image whose RPC cannot be localized over the
// height range, no tie points at all, an image no track reaches (it cannot be
// adjusted: its views overlap no other's, or its texture matched nothing).
// Thread safety: bundle_adjust() uses options.threads of TBB's threads; the
// result does not depend on the thread count.
#pragma once

#include <nlohmann/json.hpp>

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "tessera/core/rect.hpp"
#include "tessera/geometry/bias_adjustment.hpp"
#include "tessera/geometry/features.hpp"
#include "tessera/geometry/keypoint_grid.hpp"
#include "tessera/geometry/rpc.hpp"

namespace tessera::stereo {

struct AdjustImage {
  std::string id;
  std::filesystem::path image;  // band 0 is read
  geometry::RpcModel rpc;
  // The image's keypoint file (keypoint_grid.hpp, detected once for the
  // AOI); empty: its keypoints are detected here with options.keypoints.
  std::filesystem::path keypoints;
};

using AdjustGauge = geometry::BiasGauge;
using geometry::ResidualStats;

struct BundleAdjustOptions {
  double height_min = 0, height_max = 0;  // the AOI's heights above the ellipsoid (required, min < max)
  geometry::KeypointGridOptions keypoints;  // the windows and SIFT options of step 1 (keypoint_grid.hpp)
  double ratio = 0.8;                     // Lowe's ratio test (0, 1]
  double prior_threshold_px = 30;         // epipolar band around the RPCs' prediction (> 0)
  double ransac_threshold_px = 1.0;       // affine F inliers (> 0)
  int min_window_matches = 12;            // a window's RANSAC needs this many ratio matches (>= 8)
  double loss_px = geometry::BiasAdjustmentOptions{}.loss_px;            // the solver's (bias_adjustment.hpp)
  double outlier_px = geometry::BiasAdjustmentOptions{}.outlier_px;
  double outlier_sigmas = geometry::BiasAdjustmentOptions{}.outlier_sigmas;
  AdjustGauge gauge = AdjustGauge::Reference;
  int reference = 0;                      // the reference image's index (Reference gauge)
  int max_iterations = geometry::BiasAdjustmentOptions{}.max_iterations;
  int threads = 0;                        // 0: TBB's default
  i64 memory_budget = 512LL << 20;        // half: every image's keypoints; half: the windows detected at once; then the solver's problem
  void validate(std::size_t images) const;
  nlohmann::json to_json() const;
  geometry::BiasAdjustmentOptions solver_options() const;
};

struct ImageAdjustment {
  std::string id;
  double dx = 0, dy = 0;  // the bias: corrected RPC(X) = RPC(X) + (dx, dy)
  i64 keypoints = 0, tracks = 0;
  ResidualStats before, after;
};

struct PairTies {
  int a = 0, b = 0;  // image indices, a < b
  i64 tie_points = 0;
  // Over the tracks seen in both: the residuals of both images' observations.
  ResidualStats before, after;
};

struct BundleAdjustResult {
  std::vector<ImageAdjustment> images;
  std::vector<PairTies> pairs;  // the pairs with tie points
  i64 tracks = 0, observations = 0, outliers = 0, conflicting_tracks = 0;
  i64 tracks_over_budget = 0;    // tracks the solver left out to keep within the memory budget (most views kept)
  int keypoints_per_window = 0;  // sift.max_keypoints, or fewer when every image's would not fit half the budget
  std::map<int, i64> tracks_by_views;  // views -> tracks
  ResidualStats before, after;
  int iterations = 0;
  double detect_seconds = 0, match_seconds = 0, solve_seconds = 0, seconds = 0;
  std::string gauge;
  geometry::RpcModel corrected(std::size_t image, const geometry::RpcModel& rpc) const;
  std::string brief() const;
  nlohmann::json to_json() const;
};

BundleAdjustResult bundle_adjust(const std::vector<AdjustImage>& images, const BundleAdjustOptions& options);

// The adjustment's files in `dir` (created if missing), each published
// atomically: rpcs.json (every corrected RPC as RPC-domain keys, rpc.hpp's
// rpc_to_metadata: the same inputs give the same file), <id>.RPB per image
// (the corrected RPC as the sidecar GDAL reads beside an image named <id>.*)
// and adjust.json (the options and the result, with its timings).
void write_adjustment(const std::filesystem::path& dir, const std::vector<AdjustImage>& images,
                      const BundleAdjustOptions& options, const BundleAdjustResult& result);
// The corrected RPCs of an rpcs.json, by image id. InputError naming the
// file when it is unreadable or a model is malformed.
std::map<std::string, geometry::RpcModel> read_adjusted_rpcs(const std::filesystem::path& rpcs_json);

}  // namespace tessera::stereo
