#include "tessera/raster/xy_map.hpp"

#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <limits>
#include <mutex>
#include <sstream>

#include "tessera/core/error.hpp"
#include "tessera/core/tile_grid.hpp"

namespace tessera::raster {

namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

void check_map_sink(const RasterSink& sink, const char* what) {
  const RasterInfo info = sink.info();
  if (info.bands != 2 || info.type != PixelType::F32)
    fail_input(what, " output '", sink.describe(), "' has ", info.bands, " band(s) of ", pixel_type_name(info.type),
               ": an x/y map needs 2 bands of f32");
  if (info.width <= 0 || info.height <= 0) fail_input(what, " output '", sink.describe(), "' is empty");
}

// Reads band `band` of a map source over rect as float32.
void read_as_float(const RasterSource& src, int band, const Rect& rect, Image<float>& dst, std::mutex& mutex) {
  std::unique_lock<std::mutex> lock(mutex, std::defer_lock);
  if (!src.concurrent_reads()) lock.lock();
  const PixelType t = src.info().type;
  if (t == PixelType::F32) {
    src.read(band, rect, AnyView::of(dst.view()));
    return;
  }
  visit_pixel_type(t, [&](auto zero) {
    Image<decltype(zero)> raw(rect);
    src.read(band, rect, AnyView::of(raw.view()));
    convert_pixels(AnyView::of(raw.cview()), AnyView::of(dst.view()));
  });
}

}  // namespace

// ---------------------------------------------------------------------------
// Map averaging

std::string MapAveragingOptions::validate() const {
  if (!(feather_cap >= 0) || !std::isfinite(feather_cap))
    return "feather_cap " + std::to_string(feather_cap) + ": must be a finite number >= 0 (0 = no cap)";
  return stream.validate();
}

std::string MapAveragingSummary::brief() const {
  std::ostringstream out;
  out << "stitched " << pieces << " tile maps: " << covered_pixels << " pixels covered, " << uncovered_pixels
      << " uncovered, up to " << max_overlap << " overlapping, " << seconds << " s";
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
  if (auto e = options.validate(); !e.empty()) fail_input("map averaging: ", e);
  check_map_sink(map_out, "map averaging");
  const auto t0 = std::chrono::steady_clock::now();
  const RasterInfo oi = map_out.info();
  for (std::size_t i = 0; i < pieces.size(); ++i) {
    if (pieces[i].footprint.empty())
      fail_input("map averaging: tile piece ", i, " has an empty footprint ", pieces[i].footprint);
    for (double h : pieces[i].H)
      if (!std::isfinite(h)) fail_input("map averaging: tile piece ", i, " has a non-finite homography entry");
  }

  const Rect extent{0, 0, oi.width, oi.height};
  const i64 tw = options.stream.tile_width, th = options.stream.tile_height;
  const TileGrid grid(extent, tw, th, 0);
  // Which pieces meet which tile, in list order.
  std::vector<std::vector<std::uint32_t>> candidates(static_cast<std::size_t>(grid.size()));
  for (std::size_t i = 0; i < pieces.size(); ++i) {
    const Rect f = pieces[i].footprint.intersect(extent);
    if (f.empty()) continue;
    for (i64 id : grid.tiles_meeting(f)) candidates[static_cast<std::size_t>(id)].push_back(static_cast<std::uint32_t>(i));
  }

  std::atomic<i64> covered{0};
  std::atomic<int> max_overlap{0};
  KernelSpec spec;
  spec.name = "map-averaging";
  spec.outputs = {OutputPort{"map", PixelType::F32, 2, false}};
  // Per pixel: sum w x', sum w y', sum w (doubles), contributors (int32).
  const i64 per_pixel = 3 * 8 + 4;
  spec.scratch_bytes = tw * th * per_pixel;
  const MapAveragingOptions opt = options;
  auto kernel = make_kernel(spec, [&, opt](const TileContext& ctx, const TileInputs&, const TileOutputs& out,
                                           std::span<std::byte> scratch) {
    const Rect core = ctx.tile.core;
    const std::size_t n = static_cast<std::size_t>(core.area());
    TESSERA_ASSERT(scratch.size() >= n * per_pixel, "scratch too small");
    auto* sx = reinterpret_cast<double*>(scratch.data());
    double* sy = sx + n;
    double* sw = sy + n;
    auto* count = reinterpret_cast<std::int32_t*>(sw + n);
    std::fill(sx, sx + 3 * n, 0.0);
    std::fill(count, count + n, 0);
    for (std::uint32_t idx : candidates[static_cast<std::size_t>(ctx.tile.id)]) {
      const TileMapPiece& piece = pieces[idx];
      const Rect r = piece.footprint.intersect(core);
      const Homography& H = piece.H;
      for (i64 y = r.y; y < r.bottom(); ++y) {
        for (i64 x = r.x; x < r.right(); ++x) {
          const double xd = static_cast<double>(x), yd = static_cast<double>(y);
          const double w = H[6] * xd + H[7] * yd + H[8];
          if (!(w > 0)) continue;
          const double X = (H[0] * xd + H[1] * yd + H[2]) / w, Y = (H[3] * xd + H[4] * yd + H[5]) / w;
          const double weight = piece_weight(piece.footprint, x, y, opt);
          const std::size_t k = static_cast<std::size_t>((y - core.y) * core.width + (x - core.x));
          sx[k] += weight * X;
          sy[k] += weight * Y;
          sw[k] += weight;
          ++count[k];
        }
      }
    }
    const View<float> ox = out.get<float>(0, 0), oy = out.get<float>(0, 1);
    i64 tile_covered = 0;
    int tile_overlap = 0;
    for (i64 y = core.y; y < core.bottom(); ++y)
      for (i64 x = core.x; x < core.right(); ++x) {
        const std::size_t k = static_cast<std::size_t>((y - core.y) * core.width + (x - core.x));
        if (count[k] == 0) {
          ox(x, y) = kNaN, oy(x, y) = kNaN;
          continue;
        }
        ox(x, y) = static_cast<float>(sx[k] / sw[k]);
        oy(x, y) = static_cast<float>(sy[k] / sw[k]);
        ++tile_covered;
        tile_overlap = std::max(tile_overlap, static_cast<int>(count[k]));
      }
    covered += tile_covered;
    int prev = max_overlap.load();
    while (prev < tile_overlap && !max_overlap.compare_exchange_weak(prev, tile_overlap)) {
    }
  });

  StreamOptions so = options.stream;
  so.extent = extent;
  MapAveragingSummary summary;
  summary.stream = stream(*kernel, {}, {&map_out}, so);
  summary.pieces = static_cast<i64>(pieces.size());
  summary.covered_pixels = covered.load();
  summary.uncovered_pixels = extent.area() - summary.covered_pixels;
  summary.max_overlap = max_overlap.load();
  summary.seconds = seconds_since(t0);
  return summary;
}

// ---------------------------------------------------------------------------
// Map inversion

std::string MapInversionOptions::validate() const {
  std::ostringstream err;
  if (block < 8 || block > 4096) err << "block " << block << ": must be in 8 .. 4096";
  else if (newton_iterations < 2 || newton_iterations > 50)
    err << "newton_iterations " << newton_iterations << ": must be in 2 .. 50";
  else return stream.validate();
  return err.str();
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

MapInversionSummary invert_map(const RasterSource& forward_map, RasterSink& inverse_map,
                               const MapInversionOptions& options) {
  if (auto e = options.validate(); !e.empty()) fail_input("map inversion: ", e);
  check_map_sink(inverse_map, "map inversion");
  const RasterInfo fi = forward_map.info();
  if (fi.bands != 2)
    fail_input("map inversion: forward map '", forward_map.describe(), "' has ", fi.bands,
               " bands: an x/y map has exactly 2 (x, y)");
  if (fi.width < 2 || fi.height < 2)
    fail_input("map inversion: forward map '", forward_map.describe(), "' is ", fi.width, " x ", fi.height,
               ": it needs at least 2 x 2 pixels");
  const auto t0 = std::chrono::steady_clock::now();
  const RasterInfo oi = inverse_map.info();
  const Rect fwd_extent = fi.extent();

  // Pre-pass: for every block of cells (top-left pixels in the block), the
  // box of the forward values of its pixels plus one more row and column, so
  // that the box holds every patch whose cell starts in the block.
  const i64 B = options.block;
  const i64 bcols = (fi.width + B - 1) / B, brows = (fi.height + B - 1) / B;
  struct Box {
    double x0, y0, x1, y1;
    bool any;
  };
  std::vector<Box> boxes(static_cast<std::size_t>(bcols * brows));
  std::mutex read_mutex;
  tbb::task_arena arena(options.stream.threads > 0 ? options.stream.threads : tbb::task_arena::automatic);
  arena.execute([&] {
    tbb::parallel_for(i64{0}, bcols * brows, [&](i64 k) {
      const i64 bx = k % bcols, by = k / bcols;
      const Rect r = Rect{bx * B, by * B, B + 1, B + 1}.intersect(fwd_extent);
      Image<float> mx(r), my(r);
      read_as_float(forward_map, 0, r, mx, read_mutex);
      read_as_float(forward_map, 1, r, my, read_mutex);
      Box box{std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(),
              -std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity(), false};
      for (i64 y = r.y; y < r.bottom(); ++y)
        for (i64 x = r.x; x < r.right(); ++x) {
          const float vx = mx(x, y), vy = my(x, y);
          if (!(std::isfinite(vx) && std::isfinite(vy))) continue;
          box.x0 = std::min(box.x0, double(vx)), box.x1 = std::max(box.x1, double(vx));
          box.y0 = std::min(box.y0, double(vy)), box.y1 = std::max(box.y1, double(vy));
          box.any = true;
        }
      boxes[static_cast<std::size_t>(k)] = box;
    });
  });

  // Forward window of an inverse tile: the union of the blocks whose box
  // meets the tile's pixel centres, each grown by the one extra row/column.
  const Rect inv_extent{0, 0, oi.width, oi.height};
  const TileGrid grid(inv_extent, options.stream.tile_width, options.stream.tile_height, 0);
  // The kernel visits only the cells of the blocks that meet the tile: per
  // block row, the span from the first to the last such block (a rotated
  // tile's blocks fill a fraction of the window's bounding box).
  std::vector<Rect> windows(static_cast<std::size_t>(grid.size()));
  std::vector<std::vector<CellSpan>> spans(static_cast<std::size_t>(grid.size()));
  for (i64 id = 0; id < grid.size(); ++id) {
    const Rect core = grid.tile(id).core;
    Rect w{};
    auto& tile_spans = spans[static_cast<std::size_t>(id)];
    for (i64 by = 0; by < brows; ++by) {
      i64 lo = -1, hi = -1;
      for (i64 bx = 0; bx < bcols; ++bx) {
        const Box& b = boxes[static_cast<std::size_t>(by * bcols + bx)];
        if (!b.any || b.x1 < double(core.x) || b.x0 > double(core.right() - 1) || b.y1 < double(core.y) ||
            b.y0 > double(core.bottom() - 1))
          continue;
        if (lo < 0) lo = bx;
        hi = bx;
      }
      if (lo < 0) continue;
      w = w.unite(Rect{lo * B, by * B, (hi - lo + 1) * B + 1, B + 1}.intersect(fwd_extent));
      tile_spans.push_back(CellSpan{by * B, (by + 1) * B, lo * B, (hi + 1) * B});
    }
    // The engine needs a non-empty window: one pixel holds no cell, so the
    // tile then stays NaN, as it must.
    windows[static_cast<std::size_t>(id)] = w.empty() ? Rect{0, 0, 1, 1} : w;
  }

  std::atomic<i64> inverted{0};
  KernelSpec spec;
  spec.name = "map-inversion";
  InputPort port{"forward-map", PixelType::F32, 2, 0, EdgePolicy::Nodata, 0.0, {}};
  port.window = [&windows](const Tile& t) { return windows.at(static_cast<std::size_t>(t.id)); };
  spec.inputs = {port};
  spec.outputs = {OutputPort{"inverse-map", PixelType::F32, 2, false}};
  const int iterations = options.newton_iterations;
  auto kernel = make_kernel(spec, [&, iterations](const TileContext& ctx, const TileInputs& in, const TileOutputs& out,
                                                  std::span<std::byte>) {
    const View<float> gx = out.get<float>(0, 0), gy = out.get<float>(0, 1);
    invert_cells(in.get<float>(0, 0), in.get<float>(0, 1), gx, gy, iterations, spans[static_cast<std::size_t>(ctx.tile.id)]);
    i64 n = 0;
    for (i64 y = gx.y0(); y < gx.rect().bottom(); ++y)
      for (i64 x = gx.x0(); x < gx.rect().right(); ++x) n += !std::isnan(gx(x, y));
    inverted += n;
  });
  StreamOptions so = options.stream;
  so.extent = inv_extent;
  MapInversionSummary summary;
  summary.stream = stream(*kernel, {&forward_map}, {&inverse_map}, so);
  summary.inverted_pixels = inverted.load();
  summary.uncovered_pixels = inv_extent.area() - summary.inverted_pixels;
  for (const Rect& w : windows) summary.largest_window = std::max(summary.largest_window, w.area());
  summary.seconds = seconds_since(t0);
  return summary;
}

}  // namespace tessera::raster
