#include "tessera/stereo/dsm_steps.hpp"

#include <Eigen/Dense>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <cmath>
#include <limits>

#include "tessera/core/error.hpp"
#include "tessera/core/kernel.hpp"

namespace tessera::stereo::dsm_steps {

using geometry::DsmGrid;

FootprintBox image_footprint(const PairImage& image, double h_min, double h_max, const geometry::UtmProjection& utm,
                             const std::string& what) {
  FootprintBox box{std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity(),
                   std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity()};
  const double w = static_cast<double>(image.width - 1), h = static_cast<double>(image.height - 1);
  for (const double fy : {0.0, 0.5, 1.0})
    for (const double fx : {0.0, 0.5, 1.0})
      for (const double height : {h_min, h_max}) {
        const geometry::Localization l = geometry::localize(image.rpc, fx * w, fy * h, height);
        if (!l.ok()) fail_input(what, ": the RPC cannot be inverted at image point (", fx * w, ", ", fy * h, ") height ", height);
        const Eigen::Vector2d en = utm.to_grid(l.lon, l.lat);
        box.e_min = std::min(box.e_min, en.x()), box.e_max = std::max(box.e_max, en.x());
        box.n_min = std::min(box.n_min, en.y()), box.n_max = std::max(box.n_max, en.y());
      }
  return box;
}

PairGeometry pair_geometry(const RectifiedPair& pair, const DsmGrid& grid, const ValueRange& disparities,
                           const PairwiseDsmOptions& options) {
  PairGeometry geo(pair, grid);
  geo.height_lo = pair.height_min - options.height_margin_m;
  geo.height_hi = pair.height_max + options.height_margin_m;
  geo.has_disparities = !disparities.empty();
  if (geo.has_disparities) {
    geo.disparity_floor = static_cast<i64>(std::floor(disparities.min));
    geo.disparity_ceil = static_cast<i64>(std::ceil(disparities.max));
  }
  // One linearization per block, at the block centre's reference ray at mid
  // height: the block centre goes back to the unrectified reference through
  // the homography of the rectification tile nearest the chip centre (any
  // point near the block will do: the chord steps converge from there).
  const PairImage& ref = pair.reference;
  const double cx = 0.5 * static_cast<double>(ref.width - 1), cy = 0.5 * static_cast<double>(ref.height - 1);
  const PairTile* central = &pair.tiles.front();
  double best = std::numeric_limits<double>::infinity();
  for (const PairTile& t : pair.tiles) {
    const double dx = static_cast<double>(t.core.x) + 0.5 * static_cast<double>(t.core.width) - cx;
    const double dy = static_cast<double>(t.core.y) + 0.5 * static_cast<double>(t.core.height) - cy;
    if (dx * dx + dy * dy < best) best = dx * dx + dy * dy, central = &t;
  }
  const Eigen::Matrix3d to_reference = central->H1.inverse();
  const double h_mid = 0.5 * (pair.height_min + pair.height_max);
  geo.blocks_x = (pair.width + kTriangulationBlock - 1) / kTriangulationBlock;
  geo.blocks_y = (pair.height + kTriangulationBlock - 1) / kTriangulationBlock;
  geometry::TriangulationOptions to;
  to.tolerance_m = options.triangulation_tolerance_m;
  geo.blocks.reserve(static_cast<std::size_t>(geo.blocks_x * geo.blocks_y));
  for (i64 by = 0; by < geo.blocks_y; ++by)
    for (i64 bx = 0; bx < geo.blocks_x; ++bx) {
      const Eigen::Vector3d u = to_reference * Eigen::Vector3d(static_cast<double>(bx * kTriangulationBlock) + 64.0,
                                                               static_cast<double>(by * kTriangulationBlock) + 64.0, 1.0);
      geometry::Localization l = geometry::localize(ref.rpc, u.x() / u.z(), u.y() / u.z(), h_mid);
      if (!l.ok()) l = geometry::localize(ref.rpc, cx, cy, h_mid);
      if (!l.ok()) l.lon = ref.rpc.lon_off, l.lat = ref.rpc.lat_off;
      geo.blocks.push_back({geometry::LocalTriangulator(ref.rpc, pair.secondary.rpc, l.lon, l.lat, h_mid, to),
                            geo.utm.local_model(l.lon, l.lat)});
    }
  return geo;
}

Rect secondary_map_window(const PairGeometry& geo, const Rect& window) {
  if (window.empty() || !geo.has_disparities) return Rect{};
  const Rect frame{0, 0, geo.pair->width, geo.pair->height};
  return Rect{window.x + geo.disparity_floor, window.y,
              window.width + geo.disparity_ceil - geo.disparity_floor + 1, window.height}
      .intersect(frame);
}

namespace {

double cross(const Eigen::Vector2d& o, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return (a.x() - o.x()) * (b.y() - o.y()) - (a.y() - o.y()) * (b.x() - o.x());
}

// Andrew's monotone chain: the convex hull, counter-clockwise.
std::vector<Eigen::Vector2d> convex_hull(std::vector<Eigen::Vector2d> p) {
  std::sort(p.begin(), p.end(), [](const auto& a, const auto& b) { return a.x() < b.x() || (a.x() == b.x() && a.y() < b.y()); });
  if (p.size() < 3) return p;
  std::vector<Eigen::Vector2d> h(2 * p.size());
  std::size_t k = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    while (k >= 2 && cross(h[k - 2], h[k - 1], p[i]) <= 0) --k;
    h[k++] = p[i];
  }
  for (std::size_t i = p.size() - 1, t = k + 1; i > 0; --i) {
    while (k >= t && cross(h[k - 2], h[k - 1], p[i - 1]) <= 0) --k;
    h[k++] = p[i - 1];
  }
  h.resize(k - 1);
  return h;
}

}  // namespace

std::pair<i64, i64> RectifiedRegion::rows(i64 y) const {
  if (window.empty() || y < window.y || y >= window.bottom()) return {1, 0};
  // The hull's x-range over the band of rows [y - pad, y + pad], grown by pad:
  // on each edge the extremes are at the band's ends (clamped to the edge).
  const double y0 = static_cast<double>(y) - kWindowPadPx, y1 = static_cast<double>(y) + kWindowPadPx;
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (std::size_t k = 0; k < hull.size(); ++k) {
    const Eigen::Vector2d& a = hull[k];
    const Eigen::Vector2d& b = hull[(k + 1) % hull.size()];
    const double ey0 = std::max(std::min(a.y(), b.y()), y0), ey1 = std::min(std::max(a.y(), b.y()), y1);
    if (ey0 > ey1) continue;
    if (a.y() == b.y()) {  // a horizontal edge inside the band
      lo = std::min({lo, a.x(), b.x()}), hi = std::max({hi, a.x(), b.x()});
      continue;
    }
    for (const double ey : {ey0, ey1}) {
      const double ex = a.x() + (ey - a.y()) / (b.y() - a.y()) * (b.x() - a.x());
      lo = std::min(lo, ex), hi = std::max(hi, ex);
    }
  }
  if (!(lo <= hi)) return {1, 0};
  return {std::max(window.x, static_cast<i64>(std::floor(lo - kWindowPadPx))),
          std::min(window.right() - 1, static_cast<i64>(std::ceil(hi + kWindowPadPx)))};
}

RectifiedRegion rectified_region(const PairGeometry& geo, const Rect& cells) {
  const RectifiedPair& pair = *geo.pair;
  std::vector<Eigen::Vector2d> points;
  // The cells' outer edges: corners and edge midpoints (the RPC is smooth
  // over a tile: its image of the box is bounded by these and the padding).
  for (const double fy : {0.0, 0.5, 1.0})
    for (const double fx : {0.0, 0.5, 1.0}) {
      const double i = static_cast<double>(cells.x) - 0.5 + fx * static_cast<double>(cells.width);
      const double j = static_cast<double>(cells.y) - 0.5 + fy * static_cast<double>(cells.height);
      const Eigen::Vector2d ll = geo.utm.to_geodetic(geo.grid.easting(i), geo.grid.northing(j));
      for (const double h : {geo.height_lo, geo.height_hi}) {
        const Eigen::Vector2d u = pair.reference.rpc.project(ll.x(), ll.y(), h);
        const Eigen::Vector2d r = pair.reference_to_rectified(u.x(), u.y());
        if (r.allFinite()) points.push_back(r);
      }
    }
  RectifiedRegion region;
  if (points.empty()) return region;
  region.hull = convex_hull(points);
  double x0 = std::numeric_limits<double>::infinity(), x1 = -x0, y0 = x0, y1 = -x0;
  for (const Eigen::Vector2d& p : region.hull)
    x0 = std::min(x0, p.x()), x1 = std::max(x1, p.x()), y0 = std::min(y0, p.y()), y1 = std::max(y1, p.y());
  const Rect frame{0, 0, pair.width, pair.height};
  const double lo_x = std::max(std::floor(x0 - kWindowPadPx), -1.0), hi_x = std::min(std::ceil(x1 + kWindowPadPx), double(pair.width));
  const double lo_y = std::max(std::floor(y0 - kWindowPadPx), -1.0), hi_y = std::min(std::ceil(y1 + kWindowPadPx), double(pair.height));
  if (!(lo_x < hi_x && lo_y < hi_y)) return region;
  const i64 ax = static_cast<i64>(lo_x), ay = static_cast<i64>(lo_y);
  region.window = Rect{ax, ay, static_cast<i64>(hi_x) - ax + 1, static_cast<i64>(hi_y) - ay + 1}.intersect(frame);
  return region;
}

bool triangulate_pixel(const PairGeometry& geo, i64 x, i64 y, float disparity, View<const float> ref_mx,
                       View<const float> ref_my, View<const float> sec_mx, View<const float> sec_my,
                       GroundPoint& point) {
  const float u1 = ref_mx(x, y), v1 = ref_my(x, y);
  if (!std::isfinite(u1) || !std::isfinite(v1)) return false;
  // q = (x + D, y) lies on row y: its map value is linear between the
  // pixels left and right of it.
  const double qx = static_cast<double>(x) + static_cast<double>(disparity);
  const double left = std::floor(qx);
  const double t = qx - left;
  const i64 i = static_cast<i64>(left);
  const Rect& sr = sec_mx.rect();
  if (i < sr.x || i >= sr.right() || (t > 0 && i + 1 >= sr.right())) return false;
  double u2 = sec_mx(i, y), v2 = sec_my(i, y);
  if (t > 0) {
    const double u2r = sec_mx(i + 1, y), v2r = sec_my(i + 1, y);
    u2 += t * (u2r - u2);
    v2 += t * (v2r - v2);
  }
  if (!std::isfinite(u2) || !std::isfinite(v2)) return false;
  const PairGeometry::Block& block = geo.block(x, y);
  const geometry::Triangulation tr = block.triangulator(u1, v1, u2, v2);
  if (!tr.ok()) return false;
  const Eigen::Vector2d en = block.utm.to_grid(tr.lon, tr.lat);
  point.easting = en.x();
  point.northing = en.y();
  point.h = tr.h;
  point.residual_px = tr.residual_px;
  return true;
}

namespace {

// Whether `cells` holds the DSM cell (rounded to the nearest) seen at
// unrectified reference pixel (u, v) at the allowed height nearest h (false
// when the pixel's map is unknown or the localization fails).
bool cell_at_clamped_height_in(const PairGeometry& geo, float u, float v, double h, const Rect& cells) {
  if (!std::isfinite(u) || !std::isfinite(v)) return false;
  const double hc = h < geo.height_lo ? geo.height_lo : geo.height_hi;
  const geometry::Localization loc = geometry::localize(geo.pair->reference.rpc, u, v, hc);
  if (!loc.ok()) return false;
  const Eigen::Vector2d en = geo.utm.to_grid(loc.lon, loc.lat);
  const Eigen::Vector2d c = geo.grid.cell_of(en.x(), en.y());
  return cells.contains(static_cast<i64>(std::floor(c.x() + 0.5)), static_cast<i64>(std::floor(c.y() + 0.5)));
}

constexpr double kResidualBinPx = 0.002;
constexpr int kResidualBins = 2000;  // [0, 4) px, then one overflow bin
constexpr i64 kResidualStride = 4;

struct ResidualHistogram {
  std::vector<i64> counts = std::vector<i64>(kResidualBins + 1, 0);
  void operator+=(const ResidualHistogram& o) {
    for (std::size_t k = 0; k < counts.size(); ++k) counts[k] += o.counts[k];
  }
};

// The value below which a fraction q of the histogram's samples lie (bin
// centre); the overflow bin counts as 4 px.
double histogram_quantile(const std::vector<i64>& counts, i64 total, double q) {
  const double target = q * static_cast<double>(total);
  i64 seen = 0;
  for (std::size_t k = 0; k < counts.size(); ++k) {
    seen += counts[k];
    if (static_cast<double>(seen) >= target && seen > 0)
      return std::min((static_cast<double>(k) + 0.5) * kResidualBinPx, kResidualBins * kResidualBinPx);
  }
  return kResidualBins * kResidualBinPx;
}

}  // namespace

ResidualPass residual_distribution(const PairGeometry& geo, const RasterSource& disparity, const RasterSource& ref_map,
                                   const RasterSource& sec_map, const StreamOptions& stream_options) {
  Kernel<ResidualHistogram, NoState, TilePlan> kernel{
      .spec = {.name = "dsm_residuals",
               .inputs = {{.name = "disparity", .edge = EdgePolicy::Nodata, .window = Window::Clipped},
                          {.name = "ref_map", .bands = 2, .edge = EdgePolicy::Nodata, .window = Window::Clipped},
                          {.name = "sec_map", .bands = 2, .edge = EdgePolicy::Nodata, .window = Window::Planned}},
               .min_tile = 64},
      .plan =
          [&geo](const PlanContext& ctx) {
            TilePlan p;
            p.windows = {Rect{}, Rect{}, secondary_map_window(geo, ctx.tile.core)};
            return p;
          },
      .run = [&geo](const auto& ctx, const TileInputs& in, const TileOutputs&) {
        ResidualHistogram hist;
        const View<const float> d = in.get<float>(0), rmx = in.get<float>(1, 0), rmy = in.get<float>(1, 1),
                                smx = in.get<float>(2, 0), smy = in.get<float>(2, 1);
        if (smx.rect().empty()) return hist;
        const Rect& core = ctx.tile.core;
        const i64 y_start = (core.y + kResidualStride - 1) / kResidualStride * kResidualStride;
        const i64 x_start = (core.x + kResidualStride - 1) / kResidualStride * kResidualStride;
        GroundPoint pt;
        for (i64 y = y_start; y < core.bottom(); y += kResidualStride)
          for (i64 x = x_start; x < core.right(); x += kResidualStride) {
            const float dv = d(x, y);
            if (!std::isfinite(dv) || !triangulate_pixel(geo, x, y, dv, rmx, rmy, smx, smy, pt)) continue;
            const double bin = std::floor(pt.residual_px / kResidualBinPx);
            ++hist.counts[static_cast<std::size_t>(std::clamp(bin, 0.0, double(kResidualBins)))];
          }
        return hist;
      }};
  StreamOptions so = stream_options;
  so.extent = Rect{0, 0, geo.pair->width, geo.pair->height};
  const auto result = stream(kernel, {&disparity, &ref_map, &sec_map}, {}, so);
  ResidualPass r;
  r.stream = result.stream;
  r.counts = result.summary.counts;
  for (int k = 0; k <= kResidualBins; ++k) r.edges.push_back(k * kResidualBinPx);
  r.edges.push_back(std::numeric_limits<double>::infinity());
  for (const i64 c : r.counts) r.samples += c;
  if (r.samples == 0) return r;
  r.median = histogram_quantile(r.counts, r.samples, 0.5);
  r.p95 = histogram_quantile(r.counts, r.samples, 0.95);
  // MAD: the histogram of |r - median|, from the same bins.
  std::vector<i64> deviations(r.counts.size(), 0);
  for (std::size_t k = 0; k < r.counts.size(); ++k) {
    const double centre = (static_cast<double>(k) + 0.5) * kResidualBinPx;
    const double dev = std::floor(std::abs(centre - r.median) / kResidualBinPx);
    deviations[static_cast<std::size_t>(std::clamp(dev, 0.0, double(kResidualBins)))] += r.counts[k];
  }
  r.nmad = 1.4826 * histogram_quantile(deviations, r.samples, 0.5);
  return r;
}

double automatic_residual_threshold(const ResidualPass& residuals) {
  return std::max(0.1, residuals.median + 5.0 * residuals.nmad);
}

void GatherSummary::operator+=(const GatherSummary& o) {
  kept += o.kept;
  dropped_residual += o.dropped_residual;
  dropped_height += o.dropped_height;
  dropped_mask += o.dropped_mask;
  triangulated += o.triangulated;
  heights += o.heights;
}

float cell_value(std::span<float> h, CellStatistic statistic) {
  if (h.empty()) return std::numeric_limits<float>::quiet_NaN();
  if (statistic == CellStatistic::Max) return *std::max_element(h.begin(), h.end());
  const std::size_t k = h.size() / 2;
  std::nth_element(h.begin(), h.begin() + static_cast<std::ptrdiff_t>(k), h.end());
  if (h.size() % 2 == 1) return h[k];
  const float lower = *std::max_element(h.begin(), h.begin() + static_cast<std::ptrdiff_t>(k));
  return static_cast<float>(0.5 * (static_cast<double>(lower) + static_cast<double>(h[k])));
}

namespace {

// A kept point of a tile: its cell (row-major in the tile's core) and height.
struct CellPoint {
  std::int32_t cell;
  float h;
};

struct GatherState {
  std::vector<CellPoint> points;
  std::vector<ExportedPoint> exported;  // with a point folder
  std::vector<std::int32_t> offsets;  // per cell + 1
  std::vector<float> sorted;          // heights grouped by cell
};

struct GatherPlan : TilePlan {
  std::vector<Eigen::Vector2d> hull;  // the tile's RectifiedRegion
};

}  // namespace

StreamResult<GatherSummary> gather_dsm(const PairGeometry& geo, const RasterSource& disparity,
                                       const RasterSource& ref_map, const RasterSource& sec_map,
                                       const PairwiseDsmOptions& options, ChipFile& heights, ChipFile* counts,
                                       const std::filesystem::path* point_dir) {
  const bool masked = options.mask != nullptr;
  const DsmGrid* mask_grid = masked ? &*options.mask_grid : nullptr;
  std::vector<double> mask_values = options.mask_values;
  const CellStatistic statistic = options.statistic;

  KernelSpec spec{.name = "pairwise_dsm",
                  .inputs = {{.name = "disparity", .edge = EdgePolicy::Nodata, .window = Window::Planned},
                             {.name = "ref_map", .bands = 2, .edge = EdgePolicy::Nodata, .window = Window::Planned},
                             {.name = "sec_map", .bands = 2, .edge = EdgePolicy::Nodata, .window = Window::Planned}},
                  .outputs = {{.name = "heights", .type = PixelType::F32}},
                  .min_tile = 32};
  if (masked) spec.inputs.push_back({.name = "mask", .edge = EdgePolicy::Constant, .constant = 0, .window = Window::Planned});
  if (counts) spec.outputs.push_back({.name = "counts", .type = PixelType::U16});

  // The mask cells under a rect of DSM cells (padded by one cell).
  auto mask_window = [&geo, mask_grid](const Rect& cells) {
    const double e0 = geo.grid.easting(static_cast<double>(cells.x) - 0.5);
    const double e1 = geo.grid.easting(static_cast<double>(cells.right()) - 0.5);
    const double n0 = geo.grid.northing(static_cast<double>(cells.y) - 0.5);
    const double n1 = geo.grid.northing(static_cast<double>(cells.bottom()) - 0.5);
    const Eigen::Vector2d a = mask_grid->cell_of(std::min(e0, e1), std::max(n0, n1));
    const Eigen::Vector2d b = mask_grid->cell_of(std::max(e0, e1), std::min(n0, n1));
    const i64 x0 = static_cast<i64>(std::floor(std::min(a.x(), b.x()))) - 1;
    const i64 y0 = static_cast<i64>(std::floor(std::min(a.y(), b.y()))) - 1;
    const i64 x1 = static_cast<i64>(std::ceil(std::max(a.x(), b.x()))) + 1;
    const i64 y1 = static_cast<i64>(std::ceil(std::max(a.y(), b.y()))) + 1;
    return Rect{x0, y0, x1 - x0 + 1, y1 - y0 + 1}.intersect(mask_grid->extent());
  };

  Kernel<GatherSummary, GatherState, GatherPlan> kernel{
      .spec = spec,
      .plan =
          [&geo, masked, mask_window](const PlanContext& ctx) {
            GatherPlan p;
            RectifiedRegion region = rectified_region(geo, ctx.tile.core);
            const Rect w = region.window;
            p.hull = std::move(region.hull);
            p.windows = {w, w, secondary_map_window(geo, w)};
            if (masked) p.windows.push_back(mask_window(ctx.tile.core));
            // Points (8 bytes), their sorted heights (4) and the cells' offsets (4).
            p.worker_bytes = w.area() * 12 + (ctx.tile.core.area() + 1) * 4;
            return p;
          },
      .make_state = [](const WorkerContext&) { return GatherState{}; },
      .run = [&geo, masked, mask_grid, mask_values, statistic, with_counts = counts != nullptr, point_dir](
                 const auto& ctx, const TileInputs& in, const TileOutputs& out) {
        GatherSummary sum;
        GatherState& st = ctx.state;
        const Rect& core = ctx.tile.core;
        const View<float> dst = out.get<float>(0);
        const View<const float> d = in.get<float>(0), rmx = in.get<float>(1, 0), rmy = in.get<float>(1, 1),
                                smx = in.get<float>(2, 0), smy = in.get<float>(2, 1);
        View<const float> mask;
        if (masked) mask = in.get<float>(3);
        st.points.clear();
        st.exported.clear();
        RectifiedRegion region;
        region.window = d.rect();
        region.hull = ctx.plan.hull;
        GroundPoint pt;
        if (!smx.rect().empty())
          for (i64 y = region.window.y; y < region.window.bottom(); ++y) {
            const auto [first, last] = region.rows(y);
            for (i64 x = first; x <= last; ++x) {
              const float dv = d(x, y);
              if (!std::isfinite(dv)) continue;
              ++sum.triangulated;
              if (!triangulate_pixel(geo, x, y, dv, rmx, rmy, smx, smy, pt)) continue;
              if (!(pt.h >= geo.height_lo && pt.h <= geo.height_hi)) {
                // Counted by the tile whose core holds the cell where the
                // pixel's reference ray meets the nearest allowed height: a
                // cell every tiling scans the pixel for (its own would be
                // wherever the wild height puts it, often in a tile whose
                // window does not reach the pixel, so the count would
                // depend on the tiling).
                if (cell_at_clamped_height_in(geo, rmx(x, y), rmy(x, y), pt.h, core)) ++sum.dropped_height;
                continue;
              }
              const Eigen::Vector2d c = geo.grid.cell_of(pt.easting, pt.northing);
              const i64 ci = static_cast<i64>(std::floor(c.x() + 0.5)), cj = static_cast<i64>(std::floor(c.y() + 0.5));
              if (!core.contains(ci, cj)) continue;
              if (pt.residual_px > geo.max_residual_px) {
                ++sum.dropped_residual;
                continue;
              }
              if (masked) {
                const Eigen::Vector2d m = mask_grid->cell_of(pt.easting, pt.northing);
                const i64 mi = static_cast<i64>(std::floor(m.x() + 0.5)), mj = static_cast<i64>(std::floor(m.y() + 0.5));
                if (mask.rect().contains(mi, mj)) {
                  const double v = mask(mi, mj);
                  const bool drop = mask_values.empty() ? v != 0
                                                        : std::find(mask_values.begin(), mask_values.end(), v) != mask_values.end();
                  if (drop) {
                    ++sum.dropped_mask;
                    continue;
                  }
                }
              }
              st.points.push_back({static_cast<std::int32_t>((cj - core.y) * core.width + (ci - core.x)),
                                   static_cast<float>(pt.h)});
              if (point_dir)
                st.exported.push_back({pt.easting, pt.northing, static_cast<float>(pt.h), static_cast<float>(pt.residual_px)});
            }
          }
        sum.kept = static_cast<i64>(st.points.size());
        if (point_dir && !st.exported.empty()) {
          const std::filesystem::path file = *point_dir / (std::to_string(ctx.tile.id) + ".bin");
          std::FILE* f = std::fopen(file.c_str(), "wb");
          const std::size_t n = st.exported.size();
          if (!f || std::fwrite(st.exported.data(), sizeof(ExportedPoint), n, f) != n || std::fclose(f) != 0)
            fail_input(file.string(), ": cannot write the exported points (", std::strerror(errno), ")");
        }
        // Group the heights by cell (counting sort), then one statistic per cell.
        const std::size_t cells = static_cast<std::size_t>(core.area());
        st.offsets.assign(cells + 1, 0);
        for (const CellPoint& p : st.points) ++st.offsets[static_cast<std::size_t>(p.cell) + 1];
        for (std::size_t k = 0; k < cells; ++k) st.offsets[k + 1] += st.offsets[k];
        st.sorted.resize(st.points.size());
        {
          std::vector<std::int32_t>& next = st.offsets;  // advanced while scattering, restored below
          for (const CellPoint& p : st.points) st.sorted[static_cast<std::size_t>(next[static_cast<std::size_t>(p.cell)]++)] = p.h;
          for (std::size_t k = cells; k > 0; --k) next[k] = next[k - 1];
          next[0] = 0;
        }
        View<std::uint16_t> count_view;
        if (with_counts) count_view = out.get<std::uint16_t>(1);
        for (i64 y = core.y; y < core.bottom(); ++y)
          for (i64 x = core.x; x < core.right(); ++x) {
            const std::size_t k = static_cast<std::size_t>((y - core.y) * core.width + (x - core.x));
            const std::int32_t a = st.offsets[k], b = st.offsets[k + 1];
            const float v = cell_value(std::span<float>(st.sorted.data() + a, static_cast<std::size_t>(b - a)), statistic);
            dst(x, y) = v;
            if (with_counts) count_view(x, y) = static_cast<std::uint16_t>(std::min<std::int32_t>(b - a, 65535));
          }
        sum.heights = value_range(View<const float>(dst));
        return sum;
      }};
  std::vector<const RasterSource*> inputs{&disparity, &ref_map, &sec_map};
  if (masked) inputs.push_back(options.mask);
  std::vector<RasterSink*> outputs{&heights};
  if (counts) outputs.push_back(counts);
  StreamOptions so = options.stream;
  so.extent = geo.grid.extent();
  return stream(kernel, inputs, outputs, so);
}

}  // namespace tessera::stereo::dsm_steps
