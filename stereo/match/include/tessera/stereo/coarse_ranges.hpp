// Per-region disparity ranges measured from the pair itself: a coarse
// matching pass (coarse-to-fine), for when nothing narrower than the scene's
// whole height range is known (no DEM; the SIFT matches of a rectification
// plan miss what they did not see, e.g. tall roofs without keypoints).
//
// Method (coarse_disparity_ranges):
//  1. both rasters are box-downsampled by `factor` (raster/downsample.hpp),
//     into scratch chips: a disparity of d coarse pixels is one of
//     factor * d fine pixels;
//  2. the matcher (the fine pass's algorithm and parameters) runs on the
//     coarse pair over the fine search range [dmin, dmax] scaled down (and
//     widened by one coarse pixel on each side): factor^3 times cheaper than
//     a fine pass over the same range, and its left-right check, uniqueness
//     test and speckle filter leave few outliers;
//  3. per cell of `cell` x `cell` fine pixels, the coarse disparities over the
//     cell grown by `halo` fine pixels (at depth edges the coarse pass puts
//     the edge up to a census window away) are sorted; the `trim` fraction
//     at each end is dropped as outliers, and the rest, scaled up and
//     widened by `margin` fine pixels (the coarse pass's sub-pixel and
//     resampling error), is the cell's range, clipped to [dmin, dmax].
//
// Fallback rules, per cell:
//  * measured: at least min_valid of the cell's image pixels (finite coarse
//    left pixels) have a coarse disparity: the range above;
//  * short (textureless, water, shadow, large occlusions, slivers of image
//    at the frame's edge): the union of its measured neighbours' ranges (the
//    8 cells around it) and of the range the caller's
//    MatcherOptions::ranges give over the cell (a rectification plan's
//    SIFT-match ranges); when both are empty, the nearest measured cell's
//    range (a textureless region wider than a cell: what its shores say);
//    [dmin, dmax] when no cell was measured;
//  * no image (the corners of a rotated rectified frame): nothing to match;
//    the nearest measured cell's range (DisparityRangeGrid::
//    fill_unknown_from_nearest), so that no tile falls back to [dmin, dmax]
//    for lack of information.
// A structure narrower than about 2 coarse pixels (2 factor fine pixels)
// can vanish in the downsampling; the matcher's range_margin and this
// margin are all that covers it.
//
// Memory: the coarse chips (two inputs and the disparity: 12 bytes per
// coarse pixel, 1/factor^2 of the fine pair's pixels) are scratch chip files
// beside `scratch_beside`, removed whatever happens; every step streams
// through the engine under stream_options' budget.
// Failure modes: invalid options (InputError naming the option, its value
// and what is allowed), rasters of different heights, a left raster smaller
// than one coarse pixel per cell, and what match_rasters() throws.
// Tests: tests/stereo/coarse_ranges_test.cpp (a tall block SIFT-like sparse
// matches miss, held by the coarse ranges; the fallback rules; bad options).
#pragma once

#include <filesystem>
#include <string>

#include "tessera/core/raster_source.hpp"
#include "tessera/core/stream.hpp"
#include "tessera/stereo/matcher.hpp"

namespace tessera::stereo {

struct CoarseRangeOptions {
  i64 factor = 4;             // downsampling, 2..16
  i64 cell = 64;              // grid cell side, fine pixels: a multiple of factor, >= 2 factor
  i64 halo = 16;              // fine pixels around a cell whose disparities count (0..cell; rounded up to whole coarse pixels)
  double trim = 0.005;        // fraction dropped at each end of a cell's sorted disparities, [0, 0.25]
  double min_valid = 0.2;     // fraction of a cell's image pixels that must have a disparity, (0, 1]
  int margin = 4;             // fine disparities added on both sides of a measured cell's range, 0..500
  // Throws InputError naming the option ("coarse range option cell = 50:
  // must be a multiple of factor = 4").
  void validate() const;
};

struct CoarseRangeSummary {
  i64 factor = 0;
  i64 coarse_width = 0, coarse_height = 0;
  DisparityRange searched;   // fine disparities the coarse pass searched (its coarse range times factor)
  MatchSummary coarse;       // the coarse pass's matcher run
  i64 cells = 0;             // of the grid
  i64 measured = 0;          // ranges from the coarse disparities
  i64 fallback = 0;          // too few coarse disparities (short): see the fallback rules above
  i64 no_image = 0;          // no image pixel: the nearest cell's range
  double mean_cell_width = 0;  // disparities per measured cell, mean
  double seconds = 0;        // downsampling, coarse matching and the cell ranges
  std::string brief() const;
};

// The ranges, as a grid over the left raster (cells of options.cell), for
// MatcherOptions::ranges. `matcher` is the fine pass's options: its [dmin,
// dmax] is the search range, its ranges (if set) the short cells' fallback.
DisparityRangeGrid coarse_disparity_ranges(const RasterSource& left, const RasterSource& right,
                                           const MatcherOptions& matcher, const CoarseRangeOptions& options,
                                           const StreamOptions& stream_options,
                                           const std::filesystem::path& scratch_beside,
                                           CoarseRangeSummary* summary = nullptr);

// The per-tile ranges of a rectified pair's match from its rectification
// plan (the tiles.json rectify_pair() wrote) as the pipeline's match stage
// and `tessera match --ranges` take them: sets matcher.ranges and
// matcher.dmin/dmax (the grid's envelope: the range of a tile the grid says
// nothing about). plan.source Matches or Rpc: read_plan_disparity_ranges();
// Coarse: coarse_disparity_ranges() over the envelope of the plan's RPC
// bounds, with the plan's Matches ranges as the short cells' fallback (the
// coarse grid's cells are `coarse.cell`, plan.cell is the fallback's).
// Returns the coarse pass's summary (cells = 0 for the other sources).
// Throws as read_plan_disparity_ranges() and coarse_disparity_ranges().
CoarseRangeSummary plan_match_ranges(MatcherOptions& matcher, const std::filesystem::path& tiles_json,
                                     const PlanRangeOptions& plan, const CoarseRangeOptions& coarse,
                                     const RasterSource& left, const RasterSource& right,
                                     const StreamOptions& stream_options,
                                     const std::filesystem::path& scratch_beside);

}  // namespace tessera::stereo
