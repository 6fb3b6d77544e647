// Stereo matchers as streaming tile kernels: our SGM or MGM (sgm.hpp) or OpenCV's
// StereoSGBM (matcher_opencv.hpp), behind one set of options, so that the
// CLI, the benchmarks and the dataset evaluation run either on any raster
// pair with bounded memory.
//
// Conventions as in sgm.hpp: the left raster is the reference, D(p) = q_x -
// p_x, float32 output with NaN = invalid; the right-view disparity
// (optional) is D_R(q) = p_x - q_x.
//
// Disparity ranges: one range [dmin, dmax] for the whole raster, or a
// DisparityRangeGrid (MatcherOptions::ranges): a coarse grid of cells over
// the left raster, each with its own [min, max] or no information. A tile
// then matches over the union of the known cells its left window (core +
// halo) touches, widened by range_margin on both sides; a tile touching no
// known cell uses [dmin, dmax]. The grid comes from a coarse matching pass
// (coarse_ranges.hpp: measured per cell from the pair itself), or from a
// rectification plan (plan_disparity_ranges(), read_plan_disparity_ranges()):
// per tile of the plan, its range from the SIFT matches or its RPC bound,
// painted onto the cells its footprint in the rectified frame covers.
//
// Tiling: the left input of a tile is its core grown by `path_margin` on
// every side (plus the largest |D| any tile may use when the right-view
// disparity is wanted, since a right pixel's matches lie that far away),
// clipped to the raster (so edge tiles are smaller, and their paths start at
// the raster's edge as in a whole-image run); the right input is the left window
// widened by the tile's own disparity range (NaN outside the raster, i.e.
// no match). Paths are truncated at the window's border, so tiled output
// differs from a whole-image run on a small fraction of pixels: tests/
// stereo/matcher_tile_test.cpp measures it (the target is < 0.5 % of pixels
// differing by more than 1 px). Results do not depend on the thread count.
// Memory: each tile's plan step (run by the engine over its own grid) gives
// its range, its right window and its memory: SGM's summed cost volume (W x
// H x D x 2 bytes of the padded tile) and path buffers are per-worker state
// (made once per worker, sized for the widest tile of the grid), OpenCV's
// buffers per-tile bytes. When the budget cannot hold them the engine runs
// fewer workers, then smaller tiles (not below min_tile_side(): tiles much
// smaller than the path margin would be mostly halo), which changes results
// within the tiling tolerance above. tests/stereo/matcher_ranges_test.cpp
// checks the memory, and that per-tile ranges find disparities a chip-wide
// range of the same width cannot.
//
// The intensity normalization must be the same for every tile: the
// kernel requires an explicit range, and match_rasters() computes the left
// raster's finite min and max (a streamed reduction) when the options leave
// it unset.
// Failure modes: invalid options, mismatched rasters, a malformed plan file
// or a budget too small for one tile throw InputError before any pixel
// moves. tests/stereo/matcher_options_test.cpp checks that the options'
// messages name the option, and that the disparity range has one place
// (MatcherOptions::dmin/dmax and ranges, never the nested options' own).
#pragma once

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "tessera/core/arena.hpp"
#include "tessera/core/kernel.hpp"
#include "tessera/core/raster_source.hpp"
#include "tessera/core/stream.hpp"
#include "tessera/geometry/disparity_range.hpp"
#include "tessera/stereo/matcher_opencv.hpp"
#include "tessera/stereo/sgm.hpp"

namespace tessera::stereo {

struct RectificationPlan;  // rectify.hpp

// An inclusive range of integer disparities; empty when min > max
// (tessera/geometry/disparity_range.hpp).
using geometry::DisparityRange;

// Disparity ranges per region of the left raster: cells of cell x cell
// pixels from (0, 0) covering width x height pixels (the last column and row
// may stick out); cell (c, r) holds the pixels [c * cell, (c + 1) * cell) x
// [r * cell, (r + 1) * cell). A cell without information holds an empty
// range. A default-constructed grid has no cells (no per-tile ranges).
class DisparityRangeGrid {
 public:
  DisparityRangeGrid() = default;
  // All cells empty; throws InputError unless width, height, cell > 0.
  DisparityRangeGrid(i64 width, i64 height, i64 cell);

  bool is_set() const { return !cells_.empty(); }
  i64 width() const { return width_; }
  i64 height() const { return height_; }
  i64 cell() const { return cell_; }
  i64 cols() const { return cols_; }
  i64 rows() const { return rows_; }
  const DisparityRange& at(i64 col, i64 row) const;
  // Widens cell (col, row) to hold r as well.
  void include(i64 col, i64 row, const DisparityRange& r);
  void set(i64 col, i64 row, const DisparityRange& r);
  // The union of the known cells that meet `pixels` (empty if none do).
  DisparityRange over(const Rect& pixels) const;
  DisparityRange overall() const;  // the union of every cell
  i64 known_cells() const;
  // Gives every empty cell the range of the nearest known cell (4-neighbour
  // steps; ties to the first reached in row-major order). For regions that
  // hold no image at all (the corners of a rotated rectified frame), so that
  // their tiles do not fall back to a wide chip-wide range.
  void fill_unknown_from_nearest();
  bool operator==(const DisparityRangeGrid&) const = default;

 private:
  i64 width_ = 0, height_ = 0, cell_ = 0, cols_ = 0, rows_ = 0;
  std::vector<DisparityRange> cells_;
};

// Sgm and Mgm both run sgm_match (sgm.hpp), with MatcherOptions::sgm and
// MatcherOptions::mgm (aggregation = Mgm, its own penalties) respectively.
enum class MatcherAlgo { Sgm, Mgm, OpenCvSgbm };
// "sgm", "mgm", "opencv-sgbm"; parse throws InputError naming the choices.
std::string matcher_algo_name(MatcherAlgo a);
MatcherAlgo parse_matcher_algo(const std::string& name);
// True for the algorithms that run sgm_match (Sgm, Mgm).
bool runs_sgm_match(MatcherAlgo a);

struct MatcherOptions {
  MatcherAlgo algo = MatcherAlgo::Sgm;
  // The disparity range, inclusive, -2000 <= dmin <= dmax <= 2000: the one
  // place the matcher takes its range from. Without `ranges`, every tile
  // matches over [dmin, dmax]; with `ranges`, the tiles that touch no known
  // cell do.
  int dmin = 0;
  int dmax = 63;
  // Optional per-region ranges over the left raster (see above); a tile's
  // range is the union of the known cells its left window touches, widened
  // by range_margin (0..500) on both sides. Every range used must lie in
  // [-2000, 2000].
  DisparityRangeGrid ranges;
  int range_margin = 2;
  // The parameters of each algorithm; those of `algo` are used (and
  // validated). Their dmin/dmax are not options of the matcher: each call of
  // sgm_match / opencv_sgbm_match gets a copy holding the tile's range
  // (sgm_options(range), opencv_options(range)). Leave sgm.dmin/dmax and
  // opencv.dmin/dmax at their defaults [0, 63], or equal to [dmin, dmax]:
  // validate() throws otherwise, so that a range set there is never
  // silently ignored (one set to exactly [0, 63] cannot be told from the
  // default).
  SgmOptions sgm;
  SgmOptions mgm = mgm_default_options();  // algo = mgm; keep aggregation = Mgm
  OpenCvSgbmOptions opencv;
  // Halo on every side of a tile, for path truncation and the census
  // window; 0..4096.
  i64 path_margin = 24;
  bool right_disparity = false;  // SGM and MGM only

  // The options sgm_match / opencv_sgbm_match get for a tile of range r:
  // sgm (mgm when algo = mgm; opencv) with its range replaced by r; without
  // r, by [dmin, dmax].
  SgmOptions sgm_options() const;
  SgmOptions sgm_options(const DisparityRange& r) const;
  OpenCvSgbmOptions opencv_options() const;
  OpenCvSgbmOptions opencv_options(const DisparityRange& r) const;
  // The range a tile whose left window is `window` matches over.
  DisparityRange tile_range(const Rect& window) const;
  // Throws InputError naming the first option out of range, its value and
  // what is allowed ("matcher option range_margin = 501: must lie in
  // 0..500"), then validates the options of `algo` (sgm_options() or
  // opencv_options(): "sgm option p2 = 3: must be > p1 = 7 and <= 1000").
  void validate() const;
};

// How the tiles of a job used their disparity ranges (per-tile summaries,
// combined in tile order).
struct TileRangeStats {
  i64 tiles = 0;
  i64 fallback_tiles = 0;          // touching no known cell: [dmin, dmax]
  DisparityRange envelope;         // union of every tile's range
  int widest = 0, narrowest = 0;   // disparities of the widest / narrowest tile
  double mean = 0;                 // disparities per tile, mean over tiles
  double mean_weighted = 0;        // ... weighted by the tile's core area
  // One tile's range (fallback: it touched no known cell).
  static TileRangeStats of_tile(const DisparityRange& range, bool fallback, i64 core_pixels);
  void operator+=(const TileRangeStats& o);

 private:
  double sum_ = 0, weighted_sum_ = 0;
  i64 pixels_ = 0;
};

// The matcher as a tile kernel (what match_rasters() streams): inputs 0 =
// left, 1 = right (f32, converted by the engine); outputs 0 = disparity
// (f32), and 1 = right-view disparity when options.right_disparity. The
// intensity range of the options must be set (InputError otherwise). The
// plan of a tile holds its range; its summary the valid pixels and the
// range statistics.
struct MatcherPlan : TilePlan {
  DisparityRange range;
  bool fallback = false;  // no known cell under the tile: [dmin, dmax]
};
struct MatcherWorkspace {
  PageBuffer scratch;  // SGM's (empty for OpenCV, which allocates per tile)
};
struct MatcherTileSummary {
  i64 valid = 0;
  TileRangeStats ranges;
  void operator+=(const MatcherTileSummary& o) { valid += o.valid, ranges += o.ranges; }
};
using MatcherKernel = Kernel<MatcherTileSummary, MatcherWorkspace, MatcherPlan>;
MatcherKernel matcher_kernel(const MatcherOptions& options);
// The smallest tile side the engine may shrink the matcher's tiles to.
i64 min_tile_side(const MatcherOptions& options);

struct MatchSummary {
  StreamSummary stream;
  MatcherAlgo algo = MatcherAlgo::Sgm;
  i64 width = 0, height = 0;
  int disparities = 0;                          // of the widest tile
  TileRangeStats ranges;                        // per-tile ranges (one range: all tiles alike)
  double intensity_min = 0, intensity_max = 0;  // the normalization used
  i64 valid = 0;                                // pixels with a disparity
  double seconds = 0;                           // including the intensity reduction
  // Million disparity evaluations per second: the sum over tiles of core
  // pixels x the tile's D, over seconds.
  double mde_per_s() const;
  std::string brief() const;
};

// The finite min and max of band 0 of a raster (its nodata excluded), as
// a streamed reduction; [v, v + 1] when it holds a single value v, [0, 1] when
// none.
std::pair<double, double> intensity_range(const RasterSource& source, const StreamOptions& stream_options);

// Streams the matcher over the left raster's extent. The sinks must have
// the left (disparity) and right (right_disparity, may be null) raster sizes,
// one band, f32; a right-view disparity needs rasters of the same size.
MatchSummary match_rasters(const RasterSource& left, const RasterSource& right, RasterSink& disparity,
                           RasterSink* right_disparity, MatcherOptions options, const StreamOptions& stream_options);

// The files of a match (write_disparity): the disparity as a float32
// GeoTIFF (NaN nodata; metadata items disparity_convention, disparity_range
// "MIN MAX" of the tiles' envelope, matcher); optionally the right-view
// disparity (D_R = x_left - x_right, SGM only) and a colour (turbo) PNG
// quicklook of the disparity over that envelope. Empty paths: not written.
struct DisparityOutputs {
  std::filesystem::path disparity;
  std::filesystem::path right_disparity;
  std::filesystem::path quicklook;
};

// match_rasters() into scratch chips beside the outputs (blocks of the
// stream's tile width), then each output published atomically; the scratch
// chips are removed whatever happens. Throws as match_rasters(), and
// InputError naming a file that cannot be written.
MatchSummary write_disparity(const RasterSource& left, const RasterSource& right, const DisparityOutputs& outputs,
                             const MatcherOptions& options, const StreamOptions& stream_options);

// Where per-tile disparity ranges come from: a rectification plan's SIFT
// matches (clamped by the RPC bound; narrow, but can miss what SIFT did not
// see, e.g. tall roofs), its RPC bound over the tile's heights (covers every
// height of the range; without a DEM, the whole scene's: as wide as the
// chip's), or a coarse matching pass over the plan's RPC envelope
// (coarse_ranges.hpp: measured from the pixels, with the plan's SIFT-match
// ranges where the coarse pass measures too little). For Coarse,
// plan_disparity_ranges() and read_plan_disparity_ranges() give the plan's
// Matches ranges (the coarse pass's fallback); plan_match_ranges() in
// coarse_ranges.hpp runs the whole of it.
enum class RangeSource { Matches, Rpc, Coarse };
// "matches", "rpc", "coarse"; parse throws InputError naming the choices.
std::string range_source_name(RangeSource s);
RangeSource parse_range_source(const std::string& name);

struct PlanRangeOptions {
  RangeSource source = RangeSource::Matches;
  i64 cell = 50;          // grid cell side, rectified pixels (>= 8)
  // Rectified pixels added around each plan tile's core footprint. A plan
  // tile's range holds for its read rect (core + the rectification's
  // overlap, 50 px by default), so up to the overlap is supported by data.
  double footprint_margin_px = 25;
  // Nearest-cell fill of cells no plan tile covers (see
  // DisparityRangeGrid::fill_unknown_from_nearest).
  bool fill_unknown = true;
  // Throws InputError naming the option, its value and what is allowed
  // ("plan range option cell = 4: must be >= 8 pixels").
  void validate() const;
};

// The plan's per-tile ranges as a grid over its rectified frame (plan.width
// x plan.height, the frame the matcher runs on): a plan tile's core (in the
// unrectified reference) is taken through its H1 into the rectified frame;
// its range [floor(min), ceil(max)] is added to every cell that quad, grown
// by footprint_margin_px, meets.
DisparityRangeGrid plan_disparity_ranges(const RectificationPlan& plan, const PlanRangeOptions& options);
// The same from the tiles.json manifest that rectify_pair() writes (keys
// rectified_width, rectified_height and per tile core, H1,
// disparity_range, rpc_disparity_range). Throws InputError naming the file
// and what is missing or malformed.
DisparityRangeGrid read_plan_disparity_ranges(const std::filesystem::path& tiles_json, const PlanRangeOptions& options);

}  // namespace tessera::stereo
