#include "tessera/stereo/building_mask.hpp"

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "tessera/core/error.hpp"
#include "tessera/core/kernel.hpp"
#include "tessera/raster/morphology.hpp"

namespace tessera::stereo {
namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

i64 cells_of(double metres, double cell_m) { return std::max<i64>(0, static_cast<i64>(std::llround(metres / cell_m))); }

// The opening's radius and the fit window's half width, in cells.
struct Radii {
  i64 opening = 0, fit = 0;
};
Radii radii(double cell_m, const BuildingMaskOptions& o) {
  return {std::max<i64>(1, cells_of(0.5 * o.max_building_m, cell_m)), std::max<i64>(1, cells_of(0.5 * o.fit_window_m, cell_m))};
}

// Weights w such that sum w(u, v) z(x + u, y + v) over the full window gives
// the second-order coefficients (d, e, f) of z = a + b X + c Y + d X^2 + e X Y
// + f Y^2 (X, Y in metres, Y north), by least squares.
struct QuadraticFit {
  i64 q = 1;
  std::vector<double> wd, we, wf;
  QuadraticFit(i64 half, double cell_m) : q(half) {
    const i64 n = (2 * q + 1) * (2 * q + 1);
    Eigen::MatrixXd a(n, 6);
    i64 k = 0;
    for (i64 v = -q; v <= q; ++v)
      for (i64 u = -q; u <= q; ++u, ++k) {
        const double x = double(u) * cell_m, y = -double(v) * cell_m;
        a.row(k) << 1, x, y, x * x, x * y, y * y;
      }
    const Eigen::MatrixXd pinv = (a.transpose() * a).ldlt().solve(a.transpose());
    for (i64 j = 0; j < n; ++j) wd.push_back(pinv(3, j)), we.push_back(pinv(4, j)), wf.push_back(pinv(5, j));
  }
  // The smaller |principal curvature| at (x, y), or +inf when a cell of the
  // window is missing (or outside the view).
  double min_curvature(View<const float> z, i64 x, i64 y) const {
    if (!z.rect().contains(Rect{x - q, y - q, 2 * q + 1, 2 * q + 1})) return std::numeric_limits<double>::infinity();
    double d = 0, e = 0, f = 0;
    std::size_t k = 0;
    for (i64 v = -q; v <= q; ++v) {
      const float* row = &z(x - q, y + v);
      for (i64 u = 0; u <= 2 * q; ++u, ++k) {
        const double h = row[u];
        if (std::isnan(h)) return std::numeric_limits<double>::infinity();
        d += wd[k] * h, e += we[k] * h, f += wf[k] * h;
      }
    }
    // Hessian [[2d, e], [e, 2f]]: eigenvalues (d + f) +- sqrt((d - f)^2 + e^2).
    const double mean = d + f, spread = std::sqrt((d - f) * (d - f) + e * e);
    return std::min(std::abs(mean + spread), std::abs(mean - spread));
  }
};

Rect grown(const Rect& r, i64 by) { return Rect{r.x - by, r.y - by, r.width + 2 * by, r.height + 2 * by}; }

}  // namespace

void BuildingMaskOptions::validate(double cell_m) const {
  const char* what = "building mask option ";
  if (!(cell_m > 0 && std::isfinite(cell_m))) fail_input("building mask: the DSM's cell size ", cell_m, " m must be > 0");
  if (!(min_height_m > 0 && min_height_m < 1000)) fail_input(what, "min_height_m = ", min_height_m, ": must lie in (0, 1000) m");
  if (!(max_building_m > 0 && max_building_m <= 10000))
    fail_input(what, "max_building_m = ", max_building_m, ": must lie in (0, 10000] m");
  if (!(fit_window_m >= 3 * cell_m && fit_window_m <= 100 * cell_m))
    fail_input(what, "fit_window_m = ", fit_window_m, ": must lie in [3, 100] cells of ", cell_m, " m");
  if (!(max_curvature > 0 && std::isfinite(max_curvature)))
    fail_input(what, "max_curvature = ", max_curvature, ": must be > 0 (1/m)");
}

i64 building_mask_halo(double cell_m, const BuildingMaskOptions& options) {
  const Radii r = radii(cell_m, options);
  return 2 * r.opening + r.fit + 2;
}

BuildingMaskCounts classify_buildings(View<const float> dsm, double cell_m, const BuildingMaskOptions& options,
                                      View<std::uint8_t> mask) {
  options.validate(cell_m);
  const Rect out = mask.rect();
  if (!dsm.rect().contains(out))
    fail_input("building mask: the mask's rect ", out, " is not inside the DSM's ", dsm.rect());
  BuildingMaskCounts counts;
  if (out.empty()) return counts;
  const Radii r = radii(cell_m, options);
  const i64 grow = r.fit + 1;  // step 4's growth
  // The rects each step needs (see the header: halo = 2 R + q + 2).
  // Cells outside the DSM are not roof-like: the erosion of step 4 sees
  // them as 0 (as a streamed tile sees the NaN beyond the raster's edge).
  const Rect smooth_rect = grown(out, grow + 1);
  const Rect ground_rect = smooth_rect.intersect(dsm.rect());
  const Rect eroded_rect = grown(ground_rect, r.opening).intersect(dsm.rect());

  Image<float> eroded(eroded_rect), ground(ground_rect);
  raster::min_filter(dsm, eroded.view(), r.opening);
  // The erosion exists only on cells with data: beyond the raster's edge (a
  // tile's padding) or in a gap, a clipped window's minimum would otherwise
  // raise the dilation near the edge, and tiles would disagree with the whole.
  for (i64 y = eroded_rect.y; y < eroded_rect.bottom(); ++y)
    for (i64 x = eroded_rect.x; x < eroded_rect.right(); ++x)
      if (std::isnan(dsm(x, y))) eroded(x, y) = kNaN;
  raster::max_filter(eroded.cview(), ground.view(), r.opening);

  // Steps 2 and 3 over smooth_rect: 1 = elevated, 2 = elevated and roof-like.
  const QuadraticFit fit(r.fit, cell_m);
  Image<float> roof(smooth_rect, 0.0f), elevated(smooth_rect, 0.0f);
  for (i64 y = ground_rect.y; y < ground_rect.bottom(); ++y)
    for (i64 x = ground_rect.x; x < ground_rect.right(); ++x) {
      const float h = dsm(x, y), g = ground(x, y);
      if (std::isnan(h) || std::isnan(g) || h - g <= options.min_height_m) continue;
      elevated(x, y) = 1.0f;
      if (fit.min_curvature(dsm, x, y) < options.max_curvature) roof(x, y) = 1.0f;
    }
  // Step 4: erode by one cell, grow back by `grow` within the elevated cells.
  const Rect core_rect = grown(out, grow);
  Image<float> core(core_rect);
  raster::min_filter(roof.cview(), core.view(), 1);
  Image<float> grown_core(out);
  raster::max_filter(core.cview(), grown_core.view(), grow);
  for (i64 y = out.y; y < out.bottom(); ++y)
    for (i64 x = out.x; x < out.right(); ++x) {
      const bool valid = !std::isnan(dsm(x, y)), up = elevated(x, y) > 0;
      const bool building = up && grown_core(x, y) > 0;
      mask(x, y) = building ? 1 : 0;
      ++counts.cells, counts.valid += valid, counts.elevated += up, counts.buildings += building;
    }
  return counts;
}

BuildingMaskSummary write_building_mask(const RasterSource& dsm, double cell_m, RasterSink& out,
                                        const BuildingMaskOptions& options, const StreamOptions& stream_options) {
  options.validate(cell_m);
  const RasterInfo in = dsm.info(), oi = out.info();
  if (in.bands != 1 || in.width != oi.width || in.height != oi.height || oi.type != PixelType::U8)
    fail_input(dsm.describe(), ": a building mask needs one band of the mask's size (", oi.width, " x ", oi.height,
               ") and a UInt8 mask");
  const i64 halo = building_mask_halo(cell_m, options);
  const Kernel<BuildingMaskCounts> kernel{
      .spec = {.name = "building_mask",
               .halo = halo,
               .inputs = {{.name = "dsm", .edge = EdgePolicy::Nodata}},
               .outputs = {{.name = "mask", .type = PixelType::U8}},
               // The opening's two float copies and the step rasters of a window.
               .tile_bytes = 4 * static_cast<i64>(sizeof(float)) * (stream_options.tile_width + 2 * halo) *
                             (stream_options.tile_height + 2 * halo),
               .min_tile = 16},
      .run = [&](const auto&, const TileInputs& tin, const TileOutputs& tout) {
        return classify_buildings(tin.get<float>(0), cell_m, options, tout.get<std::uint8_t>(0));
      }};
  const auto r = stream(kernel, {&dsm}, {&out}, stream_options);
  return {r.summary, r.stream};
}

}  // namespace tessera::stereo
