// Tile-to-chip stereo rectification of a pair of pushbroom images with RPC
// cameras (de Franchis et al. 2014; Patil et al. 2019; DESIGN.md section 5,
// steps 5, 6 and 12).
//
// Pushbroom epipolar curves are not straight, so one pair of homographies
// cannot rectify a large chip pair. The reference chip is cut into tiles
// (core + overlap); each tile is rectified on its own, and the chip-level
// rectification is stitched from the tiles:
//
//  1. plan (plan_rectification): per tile, both RPCs are approximated by
//     affine cameras at the tile centre (mid height) in a shared local ENU
//     frame; their affine fundamental matrix gives rectifying similarities
//     S1, S2; SIFT matches between the tile and the matching window of the
//     secondary (found through the RPCs over the height range) fix the
//     remaining vertical shear and translation V and give the disparity
//     range (matches that no height in the range explains are dropped, and
//     the RPCs over the height range bound the disparity range). Tiles with
//     too few matches borrow their neighbours' matches,
//     and if still short fall back to the RPC-only rectification (flagged).
//     S1, S2 and V are kept per tile "before the tile's own translation";
//     the translations T1, T2 then place every tile in ONE rectified frame
//     so that neighbouring tiles agree: the tile centre lands where the
//     chip-centre rectification puts it, rows agree between the views, and
//     the disparity of the tile centre at mid height is the one the
//     chip-centre rectification gives it (0 at the chip centre).
//       H1 = T1 S1          (unrectified reference -> rectified frame)
//       H2 = T2 V S2        (unrectified secondary -> rectified frame)
//  2. maps (rectify_pair): the forward x/y maps (rectified -> unrectified)
//     of both views are stitched from the tiles' inverse homographies over
//     their footprints with raster::average_tile_maps (x and y averaged where
//     tiles overlap); the inverse maps come from raster::invert_map; both
//     chips are resampled with raster::remap. All of it streams through the
//     engine under options.stream.memory_budget.
//  3. evaluation (evaluate_rectification): about 4000 world points on a 3D
//     grid over the chip and height range are projected into both
//     unrectified chips with the RPCs and through the inverse maps; the
//     statistics of |y_ref - y_sec| are the paper's rectification error.
//     Also: the row differences of SIFT matches between the rectified chips,
//     and the largest jump of the stitched maps across tile seams.
//
// Conventions: pixel centres at integer coordinates, top-left pixel centre
// (0, 0), x = column, y = row (as the RPC models of tessera::geometry);
// disparity D = q_x - p_x in the rectified frame, p in the reference, q in the
// secondary; maps are 2-band float32 (x, y), NaN where nothing maps.
// Failure modes: invalid options, rasters without the RPC's extent, a pair
// whose viewing directions are parallel (no epipolar geometry) throw
// tessera::InputError; tiles that cannot be matched fall back (never fail).
#pragma once

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <string>
#include <vector>

#include "tessera/core/raster_source.hpp"
#include "tessera/core/stream.hpp"
#include "tessera/geometry/features.hpp"
#include "tessera/geometry/keypoint_grid.hpp"
#include "tessera/geometry/rpc.hpp"
#include "tessera/raster/remap.hpp"
#include "tessera/raster/xy_map.hpp"

namespace tessera::stereo {

// One image of the pair: its pixels and its RPC (in this raster's pixel frame).
struct StereoImage {
  const RasterSource* pixels = nullptr;
  geometry::RpcModel rpc;
  std::string name;  // for messages and manifests (a path)
  // The image's keypoints, detected once for every pair it is in
  // (keypoint_grid.hpp). When both images have them, the plan matches them
  // instead of detecting SIFT per tile: each tile takes the strongest
  // sift.sift.max_keypoints of its reference tile and of its secondary
  // window. The caller holds them (and counts them against its memory).
  const geometry::KeypointGrid* keypoints = nullptr;
};

struct RectifyOptions {
  // SIFT is capped at 2000 keypoints per window: plenty for the vertical
  // alignment and the disparity range of one tile, and matching (brute
  // force, quadratic in the count) stays a fraction of the job.
  RectifyOptions() { sift.sift.max_keypoints = 2000; }

  // Tile side on the reference chip (>= 64). When the budget cannot hold one
  // tile of this side with its SIFT windows (about 260 bytes per window
  // pixel, geometry::sift_detect_bytes), the engine uses smaller tiles, down
  // to max(64, 2 overlap): RectificationPlan::stream says what it ran.
  i64 tile = 500;
  i64 overlap = 50;                // pixels added on every side of a tile's core (>= 0)
  double height_min = 0;           // world heights (m above the ellipsoid) the scene spans
  double height_max = 0;           // (height_min < height_max)
  // Optional DEM (any raster GDAL reads, georeferenced, heights above the
  // ellipsoid): each tile then uses the DEM's heights under it (plus
  // dem_margin_m) instead of [height_min, height_max] for its search window,
  // affine expansion height, match check and disparity bounds. Use
  // dem_height_range() to set height_min/max from the DEM itself.
  std::filesystem::path dem;
  double dem_margin_m = 10;
  int min_matches = 20;            // fewer: borrow the neighbours', then fall back to RPCs
  // A tile whose vertical correction V moves a corner's rows by more than
  // this (px) away from its neighbours' corrections there fitted wrong
  // matches: it takes its neighbours' (median) row shift instead, as a
  // translation (> 0).
  double max_v_departure_px = 0.5;
  geometry::SiftMatchOptions sift; // per-tile SIFT (the prior F is set per tile)
  double sift_prior_px = 30;       // distance to the RPC epipolar lines allowed for matches
  raster::MapWeight map_weight = raster::MapWeight::Uniform;  // the paper averages plainly
  raster::Interpolation interpolation = raster::Interpolation::Bicubic;
  StreamOptions stream;            // tile size, threads and memory budget of the streamed steps

  void validate() const;           // throws InputError naming the option (the SIFT and stream options too)
};

struct TileRectification {
  i64 id = 0;
  Rect core;                       // in the unrectified reference
  Rect secondary_window;           // where the tile is searched for in the secondary
  double height_min = 0, height_max = 0;  // the heights the tile was planned for (DEM or scene range)
  Eigen::Matrix3d S1 = Eigen::Matrix3d::Identity(), S2 = Eigen::Matrix3d::Identity();
  Eigen::Matrix3d V = Eigen::Matrix3d::Identity();   // vertical shear + translation from matches
  Eigen::Matrix3d H1 = Eigen::Matrix3d::Identity(), H2 = Eigen::Matrix3d::Identity();  // to the common frame
  Rect footprint1, footprint2;     // rectified pixels each view's tile covers
  i64 matches = 0;                 // SIFT matches of the tile itself (after the height check)
  i64 rejected_matches = 0;        // SIFT matches no height in the range explains
  i64 matches_used = 0;            // used for V and the range (own + borrowed)
  bool borrowed = false;           // neighbours' matches were added
  bool fallback = false;           // RPC-only rectification
  std::string fallback_reason;
  double disparity_min = 0, disparity_max = 0;          // from the matches, within the RPC bound
  double rpc_disparity_min = 0, rpc_disparity_max = 0;  // what the RPCs allow over the tile's heights
  double row_rms_before_px = 0, row_rms_after_px = 0;  // of the matches used, before/after V
  bool shear_dropped = false;      // the matches did not fix V's shear over the tile: translation only
  // V departed from the neighbours' corrections by v_departure_px (>
  // max_v_departure_px) and was replaced by their row shift; row_rms_after_px
  // is then over every match used, under the replacement.
  bool v_departed = false;
  double v_departure_px = 0;
  double affine_error_px = 0;      // max affine-vs-RPC error over the tile (both views)
  std::vector<geometry::Match> sift_matches;  // the tile's own (unrectified coordinates)
};

struct RectificationPlan {
  i64 width = 0, height = 0;       // the common rectified frame
  std::vector<TileRectification> tiles;
  i64 tiles_cols = 0, tiles_rows = 0;
  double disparity_min = 0, disparity_max = 0;  // over all tiles
  double rpc_disparity_min = 0, rpc_disparity_max = 0;  // the RPC bounds over all tiles
  i64 fallback_tiles = 0, borrowed_tiles = 0;
  i64 v_departed_tiles = 0;        // tiles whose V was replaced by their neighbours'
  StreamSummary stream;            // the tile pass: the tile size it ran with, and what fitting the budget changed
  double seconds = 0;
  nlohmann::json to_json() const;  // the tiles.json manifest
};

// The valid height range of a DEM (min, max), a streamed reduction.
std::pair<double, double> dem_height_range(const std::filesystem::path& dem, const StreamOptions& stream_options = {});

// Step 1: the per-tile homographies. Reads tiles of both images (streamed).
RectificationPlan plan_rectification(const StereoImage& reference, const StereoImage& secondary,
                                     const RectifyOptions& options);

struct RectificationEvaluation {
  i64 points = 0;                  // world points used (both projections inside both chips)
  double mean_dy = 0, median_dy = 0, p95_dy = 0, max_dy = 0;  // |y_ref - y_sec| (px)
  double mean_signed_dy = 0;       // y_ref - y_sec: a constant part is a relative RPC bias
  std::vector<double> histogram_edges;  // px
  std::vector<i64> histogram;
  i64 sift_window_px = 0;          // side of the 3 x 3 windows SIFT matched the rectified chips on
  i64 sift_matches = 0;            // between the rectified chips
  double sift_mean_dy = 0, sift_median_dy = 0, sift_mean_signed_dy = 0;
  // The same matches refined to sub-pixel by normalised cross-correlation
  // (SIFT keypoints alone are localized to a few tenths of a pixel).
  i64 refined_matches = 0;
  double refined_mean_dy = 0, refined_median_dy = 0, refined_mean_signed_dy = 0;
  double max_seam_jump_px = 0;     // largest second difference of the maps across tile seams
  double max_tile_disagreement_px = 0;  // largest distance between two tiles' maps in their overlap
  nlohmann::json to_json() const;  // rect_eval.json
};

struct RectifySummary {
  RectificationPlan plan;
  RectificationEvaluation evaluation;
  double plan_seconds = 0, maps_seconds = 0, inverse_seconds = 0, resample_seconds = 0, eval_seconds = 0;
  double seconds = 0;
  std::string brief() const;
  nlohmann::json to_json() const;
};

// Steps 1-3 with files: writes into out_dir ref_rect.tif, sec_rect.tif,
// ref_map.tif, sec_map.tif (2-band x/y), ref_invmap.tif, sec_invmap.tif,
// tiles.json, rect_eval.json and pair.json (the images, RPCs and heights it
// rectified: rectified_pair.hpp), each published atomically; intermediate
// chip files live in out_dir/work and are removed at the end.
RectifySummary rectify_pair(const StereoImage& reference, const StereoImage& secondary,
                            const RectifyOptions& options, const std::filesystem::path& out_dir);
// The files rectify_pair() publishes in out_dir, in the order listed above.
std::vector<std::filesystem::path> rectify_outputs(const std::filesystem::path& out_dir);

// Step 3 on maps already made (inverse maps on the unrectified grids,
// forward maps on the rectified frame, rectified chips for the SIFT check).
RectificationEvaluation evaluate_rectification(const StereoImage& reference, const StereoImage& secondary,
                                               const RectifyOptions& options, const RectificationPlan& plan,
                                               const RasterSource& ref_forward, const RasterSource& sec_forward,
                                               const RasterSource& ref_inverse, const RasterSource& sec_inverse,
                                               const RasterSource& ref_rectified, const RasterSource& sec_rectified);

}  // namespace tessera::stereo
