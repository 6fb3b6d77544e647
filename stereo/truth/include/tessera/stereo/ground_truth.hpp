// Ground-truth disparities of a rectified pair from an aligned LiDAR DSM
// (DESIGN.md section 5, step 10; Patil et al. 2019, section 3.3).
//
// For every pixel p of the rectified reference: its x/y map value (the
// unrectified reference position) -> the RPC ray of that position onto the
// LiDAR DSM, the highest intersection -> the world point projected into the
// secondary with its RPC -> the secondary's inverse map -> q (rectified).
// D_b(p) = q_x - p_x and dy(p) = q_y - p_y (a quality layer: near 0 where the
// rectification is good). The same from the rectified secondary gives D_m,
// stored in the same sign convention (x_sec - x_ref at the secondary's pixel)
// so that a consistent pair has D_m(p_x + D_b(p), p_y) = D_b(p). The LRRL
// check keeps D_b(p) only where |D_b(p) - D_m(round(p_x + D_b(p)), p_y)| <=
// lrrl_threshold_px (and D_m likewise against D_b); what it removes are
// mostly points of one view occluded in the other.
//
// Method (the fast one, proven against exact ray casting in
// tests/stereo/ground_truth_test.cpp):
//  * LiDAR gaps (walls, water, dropouts) are bridged first by linear
//    interpolation along rows and columns, up to gaps.max_gap_cells
//    (geometry::fill_gaps, streamed with a halo that makes it exact); rays
//    that still meet a gap give no truth.
//  * The rays: exact (RPC localization at the top and bottom heights of the
//    LiDAR's range plus height_margin_m, converted to the LiDAR's UTM cells)
//    on a lattice of every 8th pixel of the UNRECTIFIED image
//    (geometry::RayLattice), interpolated bilinearly at each pixel's
//    map position: the RPC's pixel-to-ray map is a smooth rational cubic, so
//    the map's own tile seams pass through untouched. The ray is the chord
//    between its two heights; its error against the RPC's curved ray is
//    measured at every node's middle height and reported
//    (max_chord_error_m).
//  * The march onto the surface: geometry::march_to_surface (the first
//    crossing with the bilinear LiDAR surface, solved exactly patch by patch,
//    blocks wholly below the ray skipped): the highest intersection.
//  * The hit's lon/lat come from the ray's lon/lat at both heights, linear in
//    the ray parameter; the point is projected with the other image's RPC
//    (exact) and through its inverse map (bilinear between its pixels).
// Every step is a function of the pixel alone, so the rasters are the same
// bits for every tile size and thread count.
//
// Streaming: each direction is a tile kernel over the rectified frame; a
// tile's plan reads its map tile and gives its LiDAR window (the rays' ground
// footprint) and its window of the other image's inverse map. Memory follows
// the budget, not the AOI.
//
// Conventions: rectified_pair.hpp (pixel centres at integers, D = x_sec -
// x_ref, maps 2-band float32, NaN where nothing maps); the LiDAR a DSM on a
// WGS84 UTM grid (geometry/dsm_grid.hpp), heights above the ellipsoid. The
// RPCs are those stored in pair.json: a pair rectified with bias-corrected
// RPCs carries them.
// Failure modes: invalid options, a LiDAR that is not on a UTM grid or has no
// valid cell, maps of the wrong size are InputErrors naming the file.
#pragma once

#include <nlohmann/json.hpp>

#include <filesystem>
#include <limits>
#include <string>

#include "tessera/core/raster_source.hpp"
#include "tessera/core/stream.hpp"
#include "tessera/geometry/dsm_grid.hpp"
#include "tessera/geometry/raycast.hpp"
#include "tessera/geometry/rpc.hpp"
#include "tessera/stereo/rectified_pair.hpp"

namespace tessera::stereo {

struct GroundTruthOptions {
  geometry::GapFillOptions gaps;   // LiDAR gaps bridged before the rays meet it
  double lrrl_threshold_px = 1.0;  // |D_b - D_m| above this: removed
  double height_margin_m = 1.0;    // the rays start this far above the LiDAR's highest cell, end as far below its lowest
  // Cast this many reference rays again with exact per-pixel ray casting
  // (geometry::raycast_many, RaycastMethod::Exact) and report the agreement
  // and both speeds (0: no check). The rays are every k-th pixel of the
  // central block of the rectified frame (at most 1024 x 1024 pixels), so
  // the check's LiDAR window stays small.
  i64 exact_check_rays = 0;
  StreamOptions stream;
  void validate() const;           // throws InputError naming the option (the stream's too)
};

// The LiDAR with its gaps bridged (geometry::fill_gaps), streamed: a tile
// reads its core grown by the longest gap + 1 (NaN beyond the raster), so
// every cell is what the whole raster would give; with the valid heights'
// range.
struct LidarGapSummary {
  i64 filled = 0, valid = 0;
  double h_min = std::numeric_limits<double>::infinity(), h_max = -std::numeric_limits<double>::infinity();
  void operator+=(const LidarGapSummary& o);
};
LidarGapSummary bridge_lidar_gaps(const RasterSource& lidar, RasterSink& out, const geometry::GapFillOptions& gaps,
                                  const StreamOptions& stream_options);

// LRRL codes of lrrl_ref.tif / lrrl_sec.tif (UInt8).
enum LrrlCode : std::uint8_t {
  kLrrlNoTruth = 0,   // no disparity: no map value, the ray met no LiDAR surface or a gap, or the point left the other image
  kLrrlRemoved = 1,   // a disparity the other direction contradicts (or has none for)
  kLrrlKept = 2,      // a disparity the other direction confirms within the threshold
};

// One direction's counts and figures.
struct TruthDirectionSummary {
  i64 pixels = 0;              // rectified pixels whose map value lies on the unrectified image
  i64 truths = 0;              // with a disparity
  i64 gaps = 0;                // the ray crossed a LiDAR cell without data (a gap, or beyond the LiDAR's edge)
  i64 misses = 0;              // the ray met no surface
  i64 outside = 0;             // the point projects outside the other image's inverse map
  i64 localization_failed = 0; // pixels whose lattice rays the RPC could not localize
  double max_chord_error_m = 0;
  double disparity_min = 0, disparity_max = 0;  // over the truths
  double sum_abs_dy = 0, max_abs_dy = 0;
  i64 building_pixels = 0;     // with a building mask: pixels whose surface point is a building cell
  void operator+=(const TruthDirectionSummary& o);
};

// The LRRL pass's counts per direction.
struct LrrlSummary {
  i64 checked = 0, kept = 0, removed = 0;
  double removed_fraction() const { return checked ? static_cast<double>(removed) / static_cast<double>(checked) : 0; }
};

// One direction as a kernel: disparity and dy over the rectified frame (F32,
// NaN where none) from the `from` view's forward map (2-band, rectified ->
// unrectified `from` image of from_width x from_height: pixels that map
// outside it have no truth and are not counted), its RPC, the LiDAR (gaps already bridged, on
// `grid`), the other view's RPC and inverse map (2-band, unrectified other
// image -> rectified). from_reference: true for D_b (q_x - p_x), false for
// D_m (p_x - q_x: the same sign convention). h_bottom < h_top bound every ray.
TruthDirectionSummary truth_disparity(const RasterSource& from_map, const geometry::RpcModel& from_rpc,
                                      i64 from_width, i64 from_height, const RasterSource& lidar, const geometry::DsmGrid& grid,
                                      const geometry::RpcModel& to_rpc, const RasterSource& to_invmap,
                                      bool from_reference, double h_bottom, double h_top, RasterSink& disparity,
                                      RasterSink& dy, const StreamOptions& stream_options,
                                      const RasterSource* building_mask = nullptr, RasterSink* mask = nullptr);

// The LRRL check of raw D_b and D_m (F32 over the rectified frame): the kept
// disparities (NaN elsewhere) and the codes, both directions. max_abs_disparity
// bounds |D| of both rasters (the windows' reach along rows).
std::pair<LrrlSummary, LrrlSummary> lrrl_check(const RasterSource& raw_ref, const RasterSource& raw_sec,
                                               double threshold_px, double max_abs_disparity, RasterSink& kept_ref,
                                               RasterSink& code_ref, RasterSink& kept_sec, RasterSink& code_sec,
                                               const StreamOptions& stream_options);

// The fast reference rays against exact ray casting on the same pixels
// (before the LRRL check).
struct ExactCheckSummary {
  i64 rays = 0;                  // cast both ways
  i64 both = 0;                  // with a disparity from both methods
  i64 only_fast = 0, only_exact = 0;  // a disparity from one method only (a ray grazing an edge or a gap)
  double max_abs_difference_px = 0, mean_abs_difference_px = 0;  // |D_fast - D_exact| over `both`
  double exact_rays_per_second = 0;
};

struct GroundTruthSummary {
  TruthDirectionSummary ref, sec;
  ExactCheckSummary exact_check;
  LrrlSummary lrrl_ref, lrrl_sec;
  i64 lidar_cells_filled = 0;  // LiDAR gaps bridged
  double h_bottom = 0, h_top = 0;
  double seconds = 0, rays_seconds = 0;  // all; both ray passes (the exact check apart)
  double gaps_seconds = 0, lrrl_seconds = 0, export_seconds = 0;
  double rays_per_second() const;
  nlohmann::json to_json() const;  // truth.json
  std::string brief() const;
};

// The files: out_dir/disp_ref.tif (D_b after LRRL), disp_sec.tif (D_m after
// LRRL), dy_ref.tif, dy_sec.tif (float32, NaN where none), lrrl_ref.tif,
// lrrl_sec.tif (LrrlCode), truth.json (GroundTruthSummary::to_json), each
// published atomically; scratch chips in out_dir are removed.
GroundTruthSummary write_ground_truth(const RectifiedPair& pair, const std::filesystem::path& lidar,
                                      const std::filesystem::path& out_dir, const GroundTruthOptions& options);

}  // namespace tessera::stereo
