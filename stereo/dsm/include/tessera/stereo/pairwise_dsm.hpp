// The pairwise DSM of a rectified stereo pair (DESIGN.md section 5, step 8):
// every valid disparity is triangulated into a ground point, and the points
// are rasterized per cell of a UTM grid.
//
// For each rectified reference pixel p with a finite disparity D(p):
//   p and q = (p_x + D, p_y) -> the unrectified reference and secondary
//   positions through the pair's x/y maps (q's map value is linear between
//   its two neighbouring pixels: q is on p's row) -> the two-ray
//   least-squares intersection of the RPCs (geometry::LocalTriangulator,
//   linearized once per 128 x 128 block of the rectified frame) -> (E, N, h)
//   on the grid's UTM zone (geometry::LocalUtmModel of the block, within a
//   micrometre of the series), with the ray residual (px).
// A point is dropped when its residual exceeds max_residual_px, when its
// height lies outside the pair's rectification height range widened by
// height_margin_m (a point outside is a mismatch, and the bound is what makes
// the gather below exact), or when the mask raster marks its cell. The kept
// points of a cell give its height: their median (the mean of the two middle
// values for an even count) or their maximum.
//
// Streaming: the engine streams the DSM grid in tiles and gathers, for each
// tile, the rectified pixels whose points can land in it: the convex hull of
// the tile's corners and edge midpoints at the lowest and highest allowed
// heights, projected into the reference with its RPC and taken into the
// rectified frame with the rectification tiles' homographies, grown by 4
// pixels (the stitched maps differ from one tile's homography by well under
// a pixel: rect_eval.json's max_tile_disagreement_px). The hull, not its
// bounding box, is scanned: the rectified frame is rotated against the UTM
// grid, and a box would triangulate up to twice as many pixels. Every point is triangulated by every DSM tile
// whose window holds its pixel and kept only by the tile whose core holds its
// cell, so a cell's value depends on nothing but the points in it: the DSM is
// the same, bit for bit, for every tile size and thread count, with no seams;
// memory is the tile's windows and its points (never a whole-AOI point cloud).
//
// The residual threshold, when not given, comes from the residual
// distribution of a subsample of the points (every 4th pixel of every 4th
// row, streamed over the rectified frame): median + 5 x 1.4826 x MAD, and at
// least 0.1 px (a clean rectification's residuals are a few hundredths).
//
// Conventions: DESIGN.md section 3 and rectified_pair.hpp (pixel centres at
// integers, D = q_x - p_x, NaN invalid); heights in metres above the WGS84
// ellipsoid; the grid as geometry/dsm_grid.hpp (north-up, row 0 north). The
// outputs are float32 heights (NaN where no point fell) and, optionally, the
// count of kept points per cell (uint16, saturating).
// Failure modes: invalid options, a disparity raster whose size differs from
// the rectified frame, a grid or mask on another UTM zone, or a pair whose
// rays are parallel are InputErrors naming the file or option.
#pragma once

#include <nlohmann/json.hpp>

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "tessera/core/chip_file.hpp"
#include "tessera/core/raster_source.hpp"
#include "tessera/core/stream.hpp"
#include "tessera/geometry/dsm_grid.hpp"
#include "tessera/stereo/rectified_pair.hpp"

namespace tessera::stereo {

enum class CellStatistic { Median, Max };
CellStatistic parse_cell_statistic(const std::string& name);  // "median", "max"
const char* to_string(CellStatistic s);

struct PairwiseDsmOptions {
  // The output grid. Empty: cells of gsd_m on the pair's overlap (both
  // images' footprints over the height range), cell edges on multiples of
  // the cell size so that the DSMs of one AOI share their cells.
  std::optional<geometry::DsmGrid> grid;
  double gsd_m = 0;                 // 0: the reference image's ground sample at its centre, to the cm
  CellStatistic statistic = CellStatistic::Median;
  double max_residual_px = 0;       // 0: from the residual distribution (above); < 0: keep every residual
  double height_margin_m = 0;       // added to both ends of the pair's height range (>= 0)
  // Optional mask on a UTM grid of the same zone (e.g. a synthetic AOI's
  // truth/labels.tif): points whose cell of the mask holds one of
  // mask_values (any nonzero value when the list is empty) are dropped.
  const RasterSource* mask = nullptr;
  std::optional<geometry::DsmGrid> mask_grid;  // required with mask
  std::vector<double> mask_values;
  double triangulation_tolerance_m = 1e-4;  // chord steps stop below this (m)
  // write_pairwise_dsm() fills holes of fewer cells than this (dsm_holes.hpp;
  // 0: none). Filled cells keep a count of 0.
  i64 fill_holes_cells = 0;
  // write_pairwise_dsm() also writes the kept points here, for inspection:
  // binary little-endian PLY, per vertex double x (easting), double y
  // (northing), float z (height), float residual (px), in DSM tile order.
  std::filesystem::path points_ply;
  bool cog = false;                 // write_pairwise_dsm(): Cloud Optimized GeoTIFFs
  StreamOptions stream;             // DSM tile size, threads, memory budget
  void validate() const;            // InputError naming the option (the stream's too)
};

struct PairwiseDsmSummary {
  geometry::DsmGrid grid;
  i64 disparities = 0;              // finite disparities in the rectified frame
  i64 points = 0;                   // kept points (in the grid, residual, height and mask checks passed)
  i64 dropped_residual = 0;         // in the grid, residual above the threshold
  i64 dropped_height = 0;           // height outside the allowed range (where the ray meets the nearest allowed height: in the grid)
  i64 dropped_mask = 0;             // in the grid, on a masked cell
  i64 outside_or_failed = 0;        // the rest: outside the grid, or triangulation failed
  i64 triangulations = 0;           // by the gather (pixels in more than one tile's window count more than once)
  double residual_threshold_px = 0; // in effect (inf when off)
  double residual_median_px = 0, residual_nmad_px = 0, residual_p95_px = 0;  // of the subsample
  std::vector<double> residual_histogram_edges;  // px
  std::vector<i64> residual_histogram;           // of the subsample
  i64 cells = 0, valid_cells = 0;  // valid_cells includes filled ones
  i64 filled_holes = 0, filled_cells = 0;
  double completeness = 0;          // valid_cells / cells
  double height_min = 0, height_max = 0;  // of the valid cells
  StreamSummary residual_stream, dsm_stream;
  double seconds = 0;
  std::string brief() const;
  nlohmann::json to_json() const;
};

// The grid a pair's DSM gets when PairwiseDsmOptions::grid is empty.
geometry::DsmGrid default_pair_grid(const RectifiedPair& pair, double gsd_m);

// The reference image's ground sample (m) at its centre and mid height.
double reference_gsd(const RectifiedPair& pair);

// Streams the DSM of `pair` from `disparity` (the rectified frame's size)
// into `heights` (float32, the grid's size) and, when given, `counts`
// (uint16, same size). The caller commits the chips.
PairwiseDsmSummary pairwise_dsm(const RectifiedPair& pair, const RasterSource& disparity, ChipFile& heights,
                                ChipFile* counts, const PairwiseDsmOptions& options);

// pairwise_dsm() with files, and small holes filled when
// options.fill_holes_cells > 0: DSM.tif (float32 GeoTIFF, NaN nodata, the
// grid's georeferencing), with count_out the counts (uint16 GeoTIFF), and
// DSM.json (the summary); chips under out's folder while it runs, removed at
// the end; everything published atomically.
PairwiseDsmSummary write_pairwise_dsm(const RectifiedPair& pair, const std::filesystem::path& disparity,
                                      const std::filesystem::path& out, const std::filesystem::path& count_out,
                                      const PairwiseDsmOptions& options);

}  // namespace tessera::stereo
