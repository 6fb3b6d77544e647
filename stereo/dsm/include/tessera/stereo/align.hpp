// LiDAR-to-DSM alignment (DESIGN.md section 5, step 9): the translation
// (dx, dy, dz) between a LiDAR DSM and the fused stereo DSM, found by a
// coarse-to-fine search in the manner of JHU/APL's align3d, and the LiDAR
// moved by it onto the fused DSM's grid.
//
// Convention (the synthetic truth's): lidar(E, N) = fused(E - dx, N - dy) + dz,
// so the aligned LiDAR is aligned(E, N) = lidar(E + dx, N + dy) - dz.
//
// Method. Both DSMs are held in memory on their own grids (each decimated by
// block means of its valid cells, by the smallest factor that lets the two,
// their pyramids, the LiDAR's building mask and its tiles' scratch fit in the
// memory budget; factor 1 for the sizes of the paper's AOIs at a few hundred
// MiB). For a candidate (dx, dy) the height differences
// d = lidar(E + dx, N + dy) - fused(E, N) (bilinear in the LiDAR) over a
// lattice of at most max_samples fused cells valid in both give
// dz = median(d) and the cost mean(min(|d - dz|, clip_m)): a robust,
// truncated L1 that buildings, trees and changes between the dates cannot
// drag. The search: an exhaustive grid over +-max_shift_m at the coarsest
// level of a pyramid (factor 2 per level, block means), then +-2 cells
// around the best at each finer level, then +-1 cell on the full-resolution
// DSMs, the LiDAR first resampled onto the fused DSM's lattice when it is on
// another one. Every shift evaluated there is a whole number of cells (a
// lookup, no interpolation): interpolating at sub-cell shifts blurs the LiDAR
// by an amount that depends on the shift's fraction, and against a stereo
// DSM's soft edges that blur alone makes half-cell shifts look best. The
// sub-cell shift is the vertex of the quadratic fitted to the 3 x 3
// whole-cell costs around the best (on the synthetic AOI within 0.01 m of
// the truth against the true DSM, whose edges are sharp).
//
// Refinement on buildings (AlignCells): ground and trees next to buildings
// are where stereo DSMs err (shadows, occlusions, foreground fattening), and
// those errors pull the horizontal shift (on the synthetic AOI's fused DSM,
// all cells land 0.12 m east of the LiDAR's true shift, the roofs 0.03 m). So, after the search above, the
// LiDAR's building mask (building_mask.hpp, on its in-memory copy) picks the
// fused cells whose LiDAR position at the found shift is a roof, and the
// whole-cell search is repeated on those alone (+-2 cells, a new pick at the
// best, +-1 cell), and the sub-cell fit uses them. dz stays the median over
// all cells (the ground is where heights are best). A limit: the pick is made
// at a whole-cell shift, and a stereo edge fattened beyond the roof keeps a
// little weight through it (align_test.cpp: 1 m of fattening pulls all cells
// 0.30 m and the roofs 0.10 m; without fattening both are within 0.05 m).
// Auto does this when the overlap holds at least min_building_samples sampled
// roof cells, and keeps the all-cells shift otherwise (open country).
//
// Statistics before (no shift) and after: median |dh|, RMSE, NMAD of dh and
// the fraction of cells within 1 m, over the sampled cells valid in both.
//
// Failure modes: DSMs on different UTM zones (InputError), fewer than 1000
// cells valid in both (InputError: the DSMs do not overlap), invalid options,
// AlignCells::Buildings with fewer than min_building_samples roof cells.
#pragma once

#include <nlohmann/json.hpp>

#include <filesystem>
#include <string>

#include "tessera/core/raster_source.hpp"
#include "tessera/core/stream.hpp"
#include "tessera/geometry/dsm_grid.hpp"
#include "tessera/stereo/building_mask.hpp"
#include "tessera/stereo/las.hpp"

namespace tessera::stereo {

// Which fused cells decide the horizontal shift (see the header comment).
enum class AlignCells { Auto, All, Buildings };
// "auto", "all", "buildings"; InputError otherwise.
AlignCells parse_align_cells(const std::string& name);
const char* to_string(AlignCells c);

struct AlignOptions {
  double max_shift_m = 5;        // horizontal search radius (> 0)
  double clip_m = 1;             // the cost's truncation (> 0)
  i64 max_samples = 1000000;     // fused cells the cost is evaluated on (>= 1000)
  StreamOptions stream;          // memory budget (and threads of the writing pass)
  LasRasterOptions las;          // when the LiDAR is a point cloud (its stream options are `stream`)
  AlignCells cells = AlignCells::Auto;
  BuildingMaskOptions buildings; // the LiDAR's building mask
  i64 min_building_samples = 2000;  // Auto: sampled roof cells needed to refine on them (>= 100)
  void validate() const;
};

struct DsmDifference {
  i64 cells = 0;                 // valid in both
  double median_abs_m = 0, rmse_m = 0, nmad_m = 0, within_1m = 0;
  nlohmann::json to_json() const;
};

struct AlignSummary {
  double dx = 0, dy = 0, dz = 0;  // lidar(E, N) = fused(E - dx, N - dy) + dz
  double cost_m = 0;              // at the shift
  int decimation = 1;             // of the in-memory copies
  int levels = 0;                 // of the pyramid
  i64 evaluations = 0;            // cost evaluations
  std::string cells = "all";      // which cells decided dx, dy: "all" or "buildings"
  i64 building_samples = 0;       // sampled fused cells on LiDAR roofs (at the final shift)
  double all_cells_dx = 0, all_cells_dy = 0;  // the shift from all cells, before the refinement
  DsmDifference before, after;
  double seconds = 0;
  std::string brief() const;
  nlohmann::json to_json() const;
};

// The shift of `lidar` against `fused` (each with its grid).
AlignSummary align_dsms(const RasterSource& lidar, const geometry::DsmGrid& lidar_grid, const RasterSource& fused,
                        const geometry::DsmGrid& fused_grid, const AlignOptions& options);

// align_dsms() with files: LIDAR (any raster on a UTM grid, or a LAS point
// cloud, first rasterized onto FUSED's grid by las.hpp) against FUSED;
// writes OUT.tif, the aligned LiDAR on the fused DSM's grid (float32, NaN
// nodata; streamed), and OUT.json (the summary); published atomically.
AlignSummary write_aligned_lidar(const std::filesystem::path& lidar, const std::filesystem::path& fused,
                                 const std::filesystem::path& out, const AlignOptions& options);

}  // namespace tessera::stereo
