#include "tessera/raster/xy_map.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <sstream>

#include "tessera/core/error.hpp"
#include "tessera/core/timer.hpp"

namespace tessera::raster {

namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

void check_map_sink(const RasterSink& sink, const char* what) {
  const RasterInfo info = sink.info();
  if (info.bands != 2 || info.type != PixelType::F32)
    fail_input(what, " output '", sink.describe(), "' has ", info.bands, " band(s) of ", pixel_type_name(info.type),
               ": an x/y map needs 2 bands of f32");
  if (info.width <= 0 || info.height <= 0) fail_input(what, " output '", sink.describe(), "' is empty");
}

}  // namespace

// ---------------------------------------------------------------------------
// Map averaging

void MapAveragingOptions::validate() const {
  if (!(feather_cap >= 0) || !std::isfinite(feather_cap))
    fail_input("map averaging option feather_cap = ", feather_cap, ": must be a finite number >= 0 (0 = no cap)");
  stream.validate();
}

std::string MapAveragingSummary::brief() const {
  std::ostringstream out;
  out << "stitched " << pieces << " tile maps: " << covered_pixels << " pixels covered, " << uncovered_pixels
      << " uncovered, up to " << max_overlap << " overlapping, " << stream.seconds << " s";
  return out.str();
}

double piece_weight(const Rect& footprint, i64 x, i64 y, const MapAveragingOptions& options) {
  if (options.weight == MapWeight::Uniform) return 1.0;
  // A tent in x times a tent in y: along a seam the ratio of two tiles'
  // weights follows their distances across it, also near a footprint corner
  // (a single min-distance would give equal weights there).
  double wx = static_cast<double>(std::min(x - footprint.x, footprint.right() - 1 - x)) + 0.5;
  double wy = static_cast<double>(std::min(y - footprint.y, footprint.bottom() - 1 - y)) + 0.5;
  if (options.feather_cap > 0) wx = std::min(wx, options.feather_cap), wy = std::min(wy, options.feather_cap);
  return wx * wy;
}

MapAveragingSummary average_tile_maps(const std::vector<TileMapPiece>& pieces, RasterSink& map_out,
                                      const MapAveragingOptions& options) {
  options.validate();
  check_map_sink(map_out, "map averaging");
  const RasterInfo oi = map_out.info();
  for (std::size_t i = 0; i < pieces.size(); ++i) {
    if (pieces[i].footprint.empty())
      fail_input("map averaging: tile piece ", i, " has an empty footprint ", pieces[i].footprint);
    for (double h : pieces[i].H)
      if (!std::isfinite(h)) fail_input("map averaging: tile piece ", i, " has a non-finite homography entry");
  }
  const Rect extent{0, 0, oi.width, oi.height};

  // The pieces that meet a tile, in list order (the order of the sums).
  struct Plan : TilePlan {
    std::vector<std::uint32_t> pieces;
  };
  // Per pixel of a tile: sum w x', sum w y', sum w (doubles), contributors.
  struct Sums {
    std::vector<double> x, y, w;
    std::vector<std::int32_t> count;
  };
  constexpr i64 kPerPixel = 3 * 8 + 4;
  struct Coverage {
    i64 covered = 0;
    int max_overlap = 0;
    void operator+=(const Coverage& o) { covered += o.covered, max_overlap = std::max(max_overlap, o.max_overlap); }
  };
  // Each pixel sums its own pieces in list order: any tile size gives the
  // same map, so the engine may shrink tiles to fit the budget.
  const auto shared_pieces = std::make_shared<const std::vector<TileMapPiece>>(pieces);
  const Kernel<Coverage, Sums, Plan> kernel{
      .spec = {.name = "map-averaging", .outputs = {{.name = "map", .bands = 2}}, .min_tile = 16},
      .plan =
          [shared_pieces](const PlanContext& p) {
            Plan plan;
            for (std::size_t i = 0; i < shared_pieces->size(); ++i)
              if (!(*shared_pieces)[i].footprint.intersect(p.tile.core).empty())
                plan.pieces.push_back(static_cast<std::uint32_t>(i));
            plan.worker_bytes = p.tile.core.area() * kPerPixel;
            return plan;
          },
      .make_state =
          [](const WorkerContext& w) {
            const auto n = static_cast<std::size_t>(w.tile_width * w.tile_height);
            return Sums{std::vector<double>(n), std::vector<double>(n), std::vector<double>(n),
                        std::vector<std::int32_t>(n)};
          },
      .run =
          [shared_pieces, opt = options](const auto& ctx, const TileInputs&, const TileOutputs& out) {
            const Rect core = ctx.tile.core;
            Sums& s = ctx.state;
            const auto n = static_cast<std::size_t>(core.area());
            std::fill_n(s.x.begin(), n, 0.0);
            std::fill_n(s.y.begin(), n, 0.0);
            std::fill_n(s.w.begin(), n, 0.0);
            std::fill_n(s.count.begin(), n, 0);
            for (std::uint32_t idx : ctx.plan.pieces) {
              const TileMapPiece& piece = (*shared_pieces)[idx];
              const Rect r = piece.footprint.intersect(core);
              const Homography& H = piece.H;
              for (i64 y = r.y; y < r.bottom(); ++y) {
                for (i64 x = r.x; x < r.right(); ++x) {
                  const double xd = static_cast<double>(x), yd = static_cast<double>(y);
                  const double w = H[6] * xd + H[7] * yd + H[8];
                  if (!(w > 0)) continue;
                  const double X = (H[0] * xd + H[1] * yd + H[2]) / w, Y = (H[3] * xd + H[4] * yd + H[5]) / w;
                  const double weight = piece_weight(piece.footprint, x, y, opt);
                  const auto k = static_cast<std::size_t>((y - core.y) * core.width + (x - core.x));
                  s.x[k] += weight * X;
                  s.y[k] += weight * Y;
                  s.w[k] += weight;
                  ++s.count[k];
                }
              }
            }
            const View<float> ox = out.get<float>(0, 0), oy = out.get<float>(0, 1);
            Coverage c;
            for (i64 y = core.y; y < core.bottom(); ++y)
              for (i64 x = core.x; x < core.right(); ++x) {
                const auto k = static_cast<std::size_t>((y - core.y) * core.width + (x - core.x));
                if (s.count[k] == 0) {
                  ox(x, y) = kNaN, oy(x, y) = kNaN;
                  continue;
                }
                ox(x, y) = static_cast<float>(s.x[k] / s.w[k]);
                oy(x, y) = static_cast<float>(s.y[k] / s.w[k]);
                ++c.covered;
                c.max_overlap = std::max(c.max_overlap, static_cast<int>(s.count[k]));
              }
            return c;
          }};

  StreamOptions so = options.stream;
  so.extent = extent;
  const auto result = stream(kernel, {}, {&map_out}, so);
  MapAveragingSummary summary;
  summary.stream = result.stream;
  summary.pieces = static_cast<i64>(pieces.size());
  summary.covered_pixels = result.summary.covered;
  summary.uncovered_pixels = extent.area() - summary.covered_pixels;
  summary.max_overlap = result.summary.max_overlap;
  return summary;
}

// ---------------------------------------------------------------------------
// Map inversion

void MapInversionOptions::validate() const {
  if (block < 8 || block > 4096) fail_input("map inversion option block = ", block, ": must be in 8 .. 4096");
  if (newton_iterations < 2 || newton_iterations > 50)
    fail_input("map inversion option newton_iterations = ", newton_iterations, ": must be in 2 .. 50");
  stream.validate();
}

std::string MapInversionSummary::brief() const {
  std::ostringstream out;
  out << "inverted map: " << inverted_pixels << " pixels with a value, " << uncovered_pixels
      << " uncovered, largest forward window " << largest_window << " px, " << seconds << " s";
  return out.str();
}

std::array<double, 2> sample_map_bilinear(View<const float> mx, View<const float> my, double x, double y) {
  constexpr double nan = std::numeric_limits<double>::quiet_NaN();
  if (!std::isfinite(x) || !std::isfinite(y)) return {nan, nan};
  const double fx0 = std::floor(x), fy0 = std::floor(y);
  const double fx = x - fx0, fy = y - fy0;
  const auto ix = static_cast<i64>(fx0), iy = static_cast<i64>(fy0);
  std::array<double, 2> out{0, 0};
  for (int j = 0; j < 2; ++j)
    for (int i = 0; i < 2; ++i) {
      const double w = (i ? fx : 1 - fx) * (j ? fy : 1 - fy);
      if (w == 0) continue;
      if (!mx.rect().contains(ix + i, iy + j)) return {nan, nan};
      const double vx = mx(ix + i, iy + j), vy = my(ix + i, iy + j);
      if (std::isnan(vx) || std::isnan(vy)) return {nan, nan};
      out[0] += w * vx, out[1] += w * vy;
    }
  return out;
}

namespace {

// One forward-map cell as a bilinear patch P(u, v) = a + b u + c v + d u v
// (corners p00, p10 (u = 1), p01 (v = 1), p11; u, v in [0, 1]), with what
// every candidate pixel's solve shares, computed once per cell: the patch's
// centre and the inverse of its Jacobian there. (Profiling showed the
// inversion spending its time in per-pixel set-up and in Newton steps
// iterated to 1e-12 in (u, v); the set-up is now per cell and the
// iteration stops on the residual in pixels.)
struct Patch {
  double ax, ay, bx, by, cx, cy, dx, dy;
  double mx, my;              // P(0.5, 0.5) - the patch centre
  double i00, i01, i10, i11;  // inverse Jacobian at the centre
  bool nearly_affine;

  // False for a degenerate patch (no inverse at its centre).
  bool setup(const double p[4][2]) {
    ax = p[0][0], ay = p[0][1];
    bx = p[1][0] - p[0][0], by = p[1][1] - p[0][1];  // d/du
    cx = p[2][0] - p[0][0], cy = p[2][1] - p[0][1];  // d/dv
    dx = p[3][0] - p[1][0] - p[2][0] + p[0][0], dy = p[3][1] - p[1][1] - p[2][1] + p[0][1];
    const double j00 = bx + 0.5 * dx, j01 = cx + 0.5 * dx, j10 = by + 0.5 * dy, j11 = cy + 0.5 * dy;
    const double det = j00 * j11 - j01 * j10;
    if (!(std::abs(det) > 1e-12)) return false;
    const double inv = 1.0 / det;
    i00 = j11 * inv, i01 = -j01 * inv, i10 = -j10 * inv, i11 = j00 * inv;
    mx = ax + 0.5 * bx + 0.5 * cx + 0.25 * dx, my = ay + 0.5 * by + 0.5 * cy + 0.25 * dy;
    nearly_affine = std::abs(dx) + std::abs(dy) < 0.05 * (std::abs(bx) + std::abs(by) + std::abs(cx) + std::abs(cy));
    return true;
  }

  // Solves P(u, v) = q; true when the solution lies in the unit square.
  bool solve(double qx, double qy, int iterations, double& u, double& v) const {
    // Start from the solution of the patch's affine part at its centre
    // (exact for parallelograms), so Newton needs zero to two steps.
    {
      const double rx = mx - qx, ry = my - qy;
      u = 0.5 - (i00 * rx + i01 * ry);
      v = 0.5 - (i10 * rx + i11 * ry);
    }
    // A nearly affine patch (the common case): the guess is within a small
    // fraction of a cell of the solution, so a guess far outside the unit
    // square rejects q without iterating.
    if (nearly_affine && !(u > -0.25 && u < 1.25 && v > -0.25 && v < 1.25)) return false;
    for (int it = 0;; ++it) {
      const double rx = ax + bx * u + cx * v + dx * u * v - qx;
      const double ry = ay + by * u + cy * v + dy * u * v - qy;
      // Converged: 1e-9 px is far below float32 storage of the result
      // (1e-4 px at coordinates in the thousands) and far above the rounding
      // of this arithmetic in double (~1e-12 px).
      if (std::abs(rx) < 1e-9 && std::abs(ry) < 1e-9) break;
      if (it == iterations) return false;  // no convergence (a far start on a strongly curved patch)
      if (nearly_affine && it < 2) {
        // Chord step with the centre's inverse Jacobian (no division): on a
        // nearly affine patch it contracts the error by about the patch's
        // relative bilinear term, so one step usually converges.
        u -= i00 * rx + i01 * ry;
        v -= i10 * rx + i11 * ry;
        continue;
      }
      const double j00 = bx + dx * v, j01 = cx + dx * u, j10 = by + dy * v, j11 = cy + dy * u;
      const double det = j00 * j11 - j01 * j10;
      if (!(std::abs(det) > 1e-12)) return false;
      const double inv = 1.0 / det;
      u -= (j11 * rx - j01 * ry) * inv;
      v -= (-j10 * rx + j00 * ry) * inv;
    }
    constexpr double eps = 1e-9;
    return u >= -eps && u <= 1 + eps && v >= -eps && v <= 1 + eps;
  }
};

// ceil/floor of a value within the tile's range (|v| < 2^62),
// without a libm call.
inline i64 ceil_to_i64(double v) {
  const auto t = static_cast<i64>(v);
  return t + (static_cast<double>(t) < v);
}
inline i64 floor_to_i64(double v) {
  const auto t = static_cast<i64>(v);
  return t - (static_cast<double>(t) > v);
}

// Cells (by their top-left pixel) i in [i0, i1), j in [j0, j1).
struct CellSpan {
  i64 j0, j1, i0, i1;
};

// invert_map_tile over the cells of `spans` only (in row-major order, so the
// first-cell-wins rule gives the same result as over every cell, as long as
// the spans hold every cell whose patch meets the tile).
void invert_cells(View<const float> fx, View<const float> fy, View<float> gx, View<float> gy, int newton_iterations,
                  const std::vector<CellSpan>& spans) {
  TESSERA_ASSERT(fx.rect() == fy.rect() && gx.rect() == gy.rect(), "map band rects differ");
  gx.fill(kNaN);
  gy.fill(kNaN);
  const Rect out = gx.rect();
  const Rect in = fx.rect();
  for (const CellSpan& span : spans) {
    for (i64 j = std::max(span.j0, in.y); j < std::min(span.j1, in.bottom() - 1); ++j) {
      for (i64 i = std::max(span.i0, in.x); i < std::min(span.i1, in.right() - 1); ++i) {
        const double p[4][2] = {{fx(i, j), fy(i, j)},
                                {fx(i + 1, j), fy(i + 1, j)},
                                {fx(i, j + 1), fy(i, j + 1)},
                                {fx(i + 1, j + 1), fy(i + 1, j + 1)}};
        double lo_x = p[0][0], hi_x = p[0][0], lo_y = p[0][1], hi_y = p[0][1];
        bool finite = true;
        for (const auto& c : p) {
          finite = finite && std::isfinite(c[0]) && std::isfinite(c[1]);
          lo_x = std::min(lo_x, c[0]), hi_x = std::max(hi_x, c[0]);
          lo_y = std::min(lo_y, c[1]), hi_y = std::max(hi_y, c[1]);
        }
        if (!finite) continue;
        // Integer pixel centres inside the patch's box and the tile (boxes off
        // the tile are the common case: reject them before any rounding).
        if (hi_x < double(out.x) || lo_x > double(out.right() - 1) || hi_y < double(out.y) ||
            lo_y > double(out.bottom() - 1))
          continue;
        // Clamped to the tile first, so the conversions cannot overflow.
        const double tx0 = double(out.x), tx1 = double(out.right() - 1), ty0 = double(out.y), ty1 = double(out.bottom() - 1);
        const i64 qx0 = ceil_to_i64(std::max(lo_x, tx0)), qx1 = floor_to_i64(std::min(hi_x, tx1));
        const i64 qy0 = ceil_to_i64(std::max(lo_y, ty0)), qy1 = floor_to_i64(std::min(hi_y, ty1));
        Patch patch;
        if (!patch.setup(p)) continue;
        for (i64 qy = qy0; qy <= qy1; ++qy) {
          float* gxr = gx.row(qy);
          float* gyr = gy.row(qy);
          for (i64 qx = qx0; qx <= qx1; ++qx) {
            if (!std::isnan(gxr[qx - out.x])) continue;  // an earlier cell won
            double u, v;
            if (!patch.solve(static_cast<double>(qx), static_cast<double>(qy), newton_iterations, u, v)) continue;
            gxr[qx - out.x] = static_cast<float>(static_cast<double>(i) + u);
            gyr[qx - out.x] = static_cast<float>(static_cast<double>(j) + v);
          }
        }
      }
    }
  }
}

}  // namespace

void invert_map_tile(View<const float> fx, View<const float> fy, View<float> gx, View<float> gy,
                     int newton_iterations) {
  const Rect in = fx.rect();
  invert_cells(fx, fy, gx, gy, newton_iterations, {CellSpan{in.y, in.bottom(), in.x, in.right()}});
}

namespace {

// The box of the finite forward values of one block of cells (its pixels
// plus one more row and column, so that the box holds every patch whose cell
// starts in the block).
struct Box {
  double x0 = std::numeric_limits<double>::infinity(), y0 = std::numeric_limits<double>::infinity();
  double x1 = -std::numeric_limits<double>::infinity(), y1 = -std::numeric_limits<double>::infinity();
  bool any = false;
  bool meets(const Rect& core) const {
    return any && !(x1 < double(core.x) || x0 > double(core.right() - 1) || y1 < double(core.y) ||
                    y0 > double(core.bottom() - 1));
  }
};

// Boxes of the blocks, in block (tile-id) order.
struct Boxes {
  std::vector<Box> boxes;
  void operator+=(const Boxes& o) { boxes.insert(boxes.end(), o.boxes.begin(), o.boxes.end()); }
};

// The blocks of B x B cells of the forward map, streamed as tiles of B x B
// whose window reaches one pixel further right and down.
Boxes block_boxes(const RasterSource& forward_map, i64 B, const StreamOptions& options) {
  const Kernel<Boxes> kernel{
      .spec = {.name = "map-inversion-boxes",
               .inputs = {{.name = "forward-map", .bands = 2, .halo = 1, .window = Window::Clipped}}},
      .run =
          [](const auto& ctx, const TileInputs& in, const TileOutputs&) {
            const View<const float> mx = in.get<float>(0, 0), my = in.get<float>(0, 1);
            const Rect& c = ctx.tile.core;
            const Rect r = Rect{c.x, c.y, c.width + 1, c.height + 1}.intersect(mx.rect());
            Box box;
            for (i64 y = r.y; y < r.bottom(); ++y)
              for (i64 x = r.x; x < r.right(); ++x) {
                const float vx = mx(x, y), vy = my(x, y);
                if (!(std::isfinite(vx) && std::isfinite(vy))) continue;
                box.x0 = std::min(box.x0, double(vx)), box.x1 = std::max(box.x1, double(vx));
                box.y0 = std::min(box.y0, double(vy)), box.y1 = std::max(box.y1, double(vy));
                box.any = true;
              }
            return Boxes{{box}};
          }};
  StreamOptions so = options;
  so.tile_width = so.tile_height = B;
  so.extent = forward_map.info().extent();
  return stream(kernel, {&forward_map}, {}, so).summary;
}

}  // namespace

MapInversionSummary invert_map(const RasterSource& forward_map, RasterSink& inverse_map,
                               const MapInversionOptions& options) {
  options.validate();
  check_map_sink(inverse_map, "map inversion");
  const RasterInfo fi = forward_map.info();
  if (fi.bands != 2)
    fail_input("map inversion: forward map '", forward_map.describe(), "' has ", fi.bands,
               " bands: an x/y map has exactly 2 (x, y)");
  if (fi.width < 2 || fi.height < 2)
    fail_input("map inversion: forward map '", forward_map.describe(), "' is ", fi.width, " x ", fi.height,
               ": it needs at least 2 x 2 pixels");
  const Stopwatch watch;
  const RasterInfo oi = inverse_map.info();
  const Rect fwd_extent = fi.extent();
  const i64 B = options.block;
  const i64 bcols = (fi.width + B - 1) / B;
  const Boxes boxes = block_boxes(forward_map, B, options.stream);
  const double box_seconds = watch.seconds();
  TESSERA_ASSERT(static_cast<i64>(boxes.boxes.size()) == bcols * ((fi.height + B - 1) / B), "block boxes: ",
                 boxes.boxes.size());

  // An inverse tile reads the union of the blocks whose box meets its pixel
  // centres, each grown by the one extra row/column, and visits only their
  // cells: per block row, the span from the first to the last such block (a
  // rotated tile's blocks fill a fraction of the window's bounding box).
  struct Plan : TilePlan {
    std::vector<CellSpan> spans;
  };
  struct Counts {
    i64 inverted = 0, largest_window = 0;
    void operator+=(const Counts& o) { inverted += o.inverted, largest_window = std::max(largest_window, o.largest_window); }
  };
  const auto shared_boxes = std::make_shared<const std::vector<Box>>(boxes.boxes);
  const int iterations = options.newton_iterations;
  // First cell in row-major order wins whatever the tiling: any tile size
  // gives the same inverse map, so the engine may shrink tiles.
  const Kernel<Counts, NoState, Plan> kernel{
      .spec = {.name = "map-inversion",
               .inputs = {{.name = "forward-map", .bands = 2, .edge = EdgePolicy::Nodata, .window = Window::Planned}},
               .outputs = {{.name = "inverse-map", .bands = 2}},
               .min_tile = 16},
      .plan =
          [shared_boxes, B, bcols, fwd_extent](const PlanContext& p) {
            const Rect core = p.tile.core;
            const std::vector<Box>& bx = *shared_boxes;
            const i64 brows = static_cast<i64>(bx.size()) / bcols;
            Plan plan;
            Rect w{};
            for (i64 by = 0; by < brows; ++by) {
              i64 lo = -1, hi = -1;
              for (i64 c = 0; c < bcols; ++c) {
                if (!bx[static_cast<std::size_t>(by * bcols + c)].meets(core)) continue;
                if (lo < 0) lo = c;
                hi = c;
              }
              if (lo < 0) continue;
              w = w.unite(Rect{lo * B, by * B, (hi - lo + 1) * B + 1, B + 1}.intersect(fwd_extent));
              plan.spans.push_back(CellSpan{by * B, (by + 1) * B, lo * B, (hi + 1) * B});
            }
            plan.windows = {w};
            return plan;
          },
      .run =
          [iterations](const auto& ctx, const TileInputs& in, const TileOutputs& out) {
            const View<float> gx = out.get<float>(0, 0), gy = out.get<float>(0, 1);
            const View<const float> fx = in.get<float>(0, 0), fy = in.get<float>(0, 1);
            Counts c;
            c.largest_window = fx.rect().area();
            if (fx.empty()) {
              gx.fill(kNaN);
              gy.fill(kNaN);
              return c;
            }
            invert_cells(fx, fy, gx, gy, iterations, ctx.plan.spans);
            for (i64 y = gx.y0(); y < gx.rect().bottom(); ++y)
              for (i64 x = gx.x0(); x < gx.rect().right(); ++x) c.inverted += !std::isnan(gx(x, y));
            return c;
          }};
  StreamOptions so = options.stream;
  so.extent = Rect{0, 0, oi.width, oi.height};
  const auto result = stream(kernel, {&forward_map}, {&inverse_map}, so);
  MapInversionSummary summary;
  summary.stream = result.stream;
  summary.inverted_pixels = result.summary.inverted;
  summary.uncovered_pixels = so.extent.area() - summary.inverted_pixels;
  summary.largest_window = result.summary.largest_window;
  summary.box_seconds = box_seconds;
  summary.seconds = watch.seconds();
  return summary;
}

}  // namespace tessera::raster
