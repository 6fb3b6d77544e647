// The steps of pairwise_dsm() (pairwise_dsm.hpp), exposed for their tests
// (tests/stereo/pairwise_dsm_test.cpp) and for the stages that triangulate
// the same way. Conventions and failure modes: pairwise_dsm.hpp.
#pragma once

#include <filesystem>
#include <memory>
#include <span>
#include <vector>

#include "tessera/core/chip_file.hpp"
#include "tessera/core/raster_source.hpp"
#include "tessera/core/reduce.hpp"
#include "tessera/core/stream.hpp"
#include "tessera/geometry/crs.hpp"
#include "tessera/geometry/dsm_grid.hpp"
#include "tessera/geometry/triangulation.hpp"
#include "tessera/stereo/pairwise_dsm.hpp"
#include "tessera/stereo/rectified_pair.hpp"

namespace tessera::stereo::dsm_steps {

// The UTM box an image's footprint covers over a height range: its corners
// and edge midpoints localized at both heights.
struct FootprintBox {
  double e_min = 0, e_max = 0, n_min = 0, n_max = 0;
};
FootprintBox image_footprint(const PairImage& image, double h_min, double h_max, const geometry::UtmProjection& utm,
                             const std::string& what);

// Side of the rectified-frame blocks that share one linearization of the
// triangulation (a fixed grid: results do not depend on the DSM's tiles).
inline constexpr i64 kTriangulationBlock = 128;

// What every step needs of the pair, made once.
struct PairGeometry {
  PairGeometry(const RectifiedPair& p, const geometry::DsmGrid& g) : pair(&p), grid(g), utm(g.zone) {}
  const RectifiedPair* pair;
  geometry::DsmGrid grid;
  geometry::UtmProjection utm;              // the grid's zone
  double height_lo = 0, height_hi = 0;      // allowed heights (pair's range + margin)
  i64 disparity_floor = 0, disparity_ceil = 0;  // the disparity raster's range, rounded outward
  bool has_disparities = false;
  double max_residual_px = 0;               // in effect for the gather (set after the residual pass)
  // Per block of the rectified frame (row-major): the triangulation and the
  // UTM projection, both linearized at the block centre's ground point.
  struct Block {
    geometry::LocalTriangulator triangulator;
    geometry::LocalUtmModel utm;
  };
  i64 blocks_x = 0, blocks_y = 0;
  std::vector<Block> blocks;
  const Block& block(i64 x, i64 y) const {
    return blocks[static_cast<std::size_t>((y / kTriangulationBlock) * blocks_x + x / kTriangulationBlock)];
  }
};
PairGeometry pair_geometry(const RectifiedPair& pair, const geometry::DsmGrid& grid, const ValueRange& disparities,
                           const PairwiseDsmOptions& options);

// The window of the secondary's map that the disparities of `window` reach
// (with the linear interpolation's right neighbour), clipped to the frame.
Rect secondary_map_window(const PairGeometry& geo, const Rect& window);

// Where in the rectified frame the points of `cells` (a rect of the DSM
// grid) at the allowed heights come from: the convex hull of the cells'
// corners and edge midpoints at both heights, projected into the reference
// and taken into the rectified frame, grown by kWindowPadPx. rows(y) is the
// pixel range [first, last] of row y inside it (first > last when none);
// window is the bounding box of it all, clipped to the frame.
inline constexpr double kWindowPadPx = 4;
struct RectifiedRegion {
  std::vector<Eigen::Vector2d> hull;  // counter-clockwise, not grown
  Rect window;
  std::pair<i64, i64> rows(i64 y) const;
};
RectifiedRegion rectified_region(const PairGeometry& geo, const Rect& cells);

// One pixel's ground point. False (and nothing written) when a map value is
// missing, q leaves the secondary's window or the triangulation fails.
struct GroundPoint {
  double easting = 0, northing = 0, h = 0, residual_px = 0;
};
bool triangulate_pixel(const PairGeometry& geo, i64 x, i64 y, float disparity, View<const float> ref_mx,
                       View<const float> ref_my, View<const float> sec_mx, View<const float> sec_my,
                       GroundPoint& point);

// The residual distribution of every 4th pixel of every 4th row (global
// coordinates), streamed over the rectified frame: a histogram over
// [0, 4) px in 0.002 px bins plus an overflow bin, and its median, NMAD and
// 95th percentile.
struct ResidualPass {
  std::vector<double> edges;
  std::vector<i64> counts;  // edges.size() - 1 bins; the last is [4 px, inf)
  i64 samples = 0;
  double median = 0, nmad = 0, p95 = 0;
  StreamSummary stream;
};
ResidualPass residual_distribution(const PairGeometry& geo, const RasterSource& disparity, const RasterSource& ref_map,
                                   const RasterSource& sec_map, const StreamOptions& stream);
// max(0.1, median + 5 NMAD): pairwise_dsm.hpp.
double automatic_residual_threshold(const ResidualPass& residuals);

// The gather pass's per-tile counts (pixels: the rectified pixels it
// triangulated, a measure of the windows' overlap).
struct GatherSummary {
  i64 kept = 0, dropped_residual = 0, dropped_height = 0, dropped_mask = 0;
  i64 triangulated = 0;
  ValueRange heights;  // of the cells written
  void operator+=(const GatherSummary& o);
};
// With point_dir, each tile also writes its kept points to
// point_dir/<tile id>.bin (the PLY vertex layout of PairwiseDsmOptions::points_ply).
StreamResult<GatherSummary> gather_dsm(const PairGeometry& geo, const RasterSource& disparity,
                                       const RasterSource& ref_map, const RasterSource& sec_map,
                                       const PairwiseDsmOptions& options, ChipFile& heights, ChipFile* counts,
                                       const std::filesystem::path* point_dir = nullptr);

// One exported point (the PLY vertex: 24 bytes, no padding).
#pragma pack(push, 1)
struct ExportedPoint {
  double easting, northing;
  float h, residual_px;
};
#pragma pack(pop)
static_assert(sizeof(ExportedPoint) == 24);

// The statistic of one cell's heights (reorders them); NaN for none.
float cell_value(std::span<float> heights, CellStatistic statistic);

}  // namespace tessera::stereo::dsm_steps
