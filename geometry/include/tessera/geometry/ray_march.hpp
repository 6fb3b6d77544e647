// Viewing rays marched down onto a DSM tile: what the synthetic renderer
// (synth/render.hpp) and the ground truth from LiDAR (stereo/truth) share.
//
//   DsmSurface        the bilinear surface of a DSM view;
//   BlockMax          per 8 x 8-cell block the highest height a bilinear patch
//                     inside can reach, so a march skips blocks wholly below it;
//   RayLattice<N>     a tile's rays: an exact function of the image point,
//                     evaluated on a lattice of every 8th pixel and
//                     interpolated bilinearly in between (a camera's
//                     pixel-to-ray map is smooth: the interpolation error is
//                     below 1e-5 m). The first four values of a node are the
//                     ray in DSM cells (top cx, top cy, bottom cx, bottom cy);
//                     a user may carry more (e.g. the lon/lat of both ends);
//   march_to_surface  the highest (first from above) crossing of a ray with
//                     the surface, at fixed steps refined by bisection.
//
// A ray is the straight segment between its points at the top and bottom
// heights (h_top, h_top - span), parameter s in [0, 1] from the top. Rays of
// real cameras are curves in (E, N, h); over a DSM's height span their chord
// is within micrometres to millimetres of the curve (the caller checks it:
// stereo/truth reports the largest chord error it met).
//
// Conventions: DSM cell coordinates (x = column, y = row, running south; the
// centre of cell (0, 0) at (0, 0)), in the view's global coordinates; heights
// in metres above WGS84. The per-pixel steps are inline and allocate nothing.
// Every step is a pure function of its arguments and the lattice is anchored
// to the image (nodes on multiples of kSpacing), which is what makes results
// independent of the tiling and of the thread count.
//
// No data: a NaN cell makes its bilinear patches NaN. A march that samples no
// data below the highest valid cell within kGapReach cells reports a gap
// (SurfaceHit::gap: a surface may hide there) and passes through it; no data
// above every valid cell around (a ray coming in high over the DSM's edge)
// is not a gap. The renderer's DSM has none; the ground truth rejects rays
// with a gap.
#pragma once

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <vector>

#include "tessera/core/image.hpp"

namespace tessera::geometry {

// Bilinear DSM lookup at cell coordinates, clamped to the view (the engine
// has filled what lies outside the raster per its edge policy). A view one
// cell wide or high degenerates to linear (or constant) interpolation.
struct DsmSurface {
  View<const float> v;
  double operator()(double cx, double cy) const {
    const double x = std::clamp(cx, static_cast<double>(v.x0()), static_cast<double>(v.rect().right() - 1));
    const double y = std::clamp(cy, static_cast<double>(v.y0()), static_cast<double>(v.rect().bottom() - 1));
    i64 x0 = static_cast<i64>(std::floor(x)), y0 = static_cast<i64>(std::floor(y));
    x0 = std::min(x0, v.rect().right() - 2 < v.x0() ? v.x0() : v.rect().right() - 2);
    y0 = std::min(y0, v.rect().bottom() - 2 < v.y0() ? v.y0() : v.rect().bottom() - 2);
    const i64 x1 = std::min(x0 + 1, v.rect().right() - 1), y1 = std::min(y0 + 1, v.rect().bottom() - 1);
    const double fx = x - static_cast<double>(x0), fy = y - static_cast<double>(y0);
    const double top = v(x0, y0) + fx * (v(x1, y0) - v(x0, y0));
    const double bottom = v(x0, y1) + fx * (v(x1, y1) - v(x0, y1));
    return top + fy * (bottom - top);
  }
  // The corner heights of cell (i, j)'s bilinear patch, the one between
  // centres (i, j) and (i + 1, j + 1), indices clamped to the view as
  // operator() clamps: z00 = (i, j), z10 = (i + 1, j), z01 = (i, j + 1), z11.
  void corners(i64 i, i64 j, double& z00, double& z10, double& z01, double& z11) const {
    const i64 xa = std::clamp(i, v.x0(), v.rect().right() - 1), xb = std::clamp(i + 1, v.x0(), v.rect().right() - 1);
    const i64 ya = std::clamp(j, v.y0(), v.rect().bottom() - 1), yb = std::clamp(j + 1, v.y0(), v.rect().bottom() - 1);
    z00 = v(xa, ya), z10 = v(xb, ya), z01 = v(xa, yb), z11 = v(xb, yb);
  }
  // The highest valid cell within `radius` cells of (cx, cy) (-infinity if
  // none): the ceiling under which no data may hide a surface.
  double valid_max_around(double cx, double cy, i64 radius) const {
    const i64 xc = static_cast<i64>(std::lround(cx)), yc = static_cast<i64>(std::lround(cy));
    double m = -std::numeric_limits<double>::infinity();
    for (i64 y = std::max(v.y0(), yc - radius); y <= std::min(v.rect().bottom() - 1, yc + radius); ++y)
      for (i64 x = std::max(v.x0(), xc - radius); x <= std::min(v.rect().right() - 1, xc + radius); ++x)
        if (!std::isnan(v(x, y))) m = std::max(m, static_cast<double>(v(x, y)));
    return m;
  }
};

// The maximum DSM height per kBlock x kBlock block of a view, each block grown
// by one cell (bilinear interpolation reaches into the neighbours). A ray or
// a sun march above a block's maximum cannot meet the surface inside it and
// skips the block. A block holding cells without data takes the maximum of
// the valid cells of its 3 x 3 blocks instead, which bounds the gap ceilings
// (kGapReach cells) inside it: a skipped block never hides a gap either.
// Blocks are anchored to the view's origin; the marches land their skips on
// their own fixed steps, so their result does not depend on where the view
// (the tile's DSM window) starts.
class BlockMax {
 public:
  static constexpr i64 kBlock = 8;  // cells per side of a block

  explicit BlockMax(View<const float> v) : x0_(v.x0()), y0_(v.y0()) {
    constexpr float lowest = -std::numeric_limits<float>::infinity();
    cols_ = (v.width() + kBlock - 1) / kBlock;
    rows_ = (v.height() + kBlock - 1) / kBlock;
    max_.assign(static_cast<std::size_t>(cols_ * rows_), lowest);
    std::vector<char> no_data(max_.size(), 0);
    for (i64 by = 0; by < rows_; ++by)
      for (i64 bx = 0; bx < cols_; ++bx) {
        float m = lowest;
        bool nan = false;
        const i64 ya = std::max(v.y0(), y0_ + by * kBlock - 1), yb = std::min(v.rect().bottom(), y0_ + (by + 1) * kBlock + 1);
        const i64 xa = std::max(v.x0(), x0_ + bx * kBlock - 1), xb = std::min(v.rect().right(), x0_ + (bx + 1) * kBlock + 1);
        for (i64 y = ya; y < yb; ++y)
          for (i64 x = xa; x < xb; ++x) {
            if (std::isnan(v(x, y))) nan = true;
            else m = std::max(m, v(x, y));
          }
        max_[index(bx, by)] = m;
        no_data[index(bx, by)] = nan;
      }
    const std::vector<float> valid = max_;
    for (i64 by = 0; by < rows_; ++by)
      for (i64 bx = 0; bx < cols_; ++bx) {
        if (!no_data[index(bx, by)]) continue;
        float m = lowest;
        for (i64 j = std::max<i64>(0, by - 1); j <= std::min(rows_ - 1, by + 1); ++j)
          for (i64 i = std::max<i64>(0, bx - 1); i <= std::min(cols_ - 1, bx + 1); ++i) m = std::max(m, valid[index(i, j)]);
        max_[index(bx, by)] = m;
      }
    // Super-blocks of kSuper x kSuper blocks, and the view's highest.
    scols_ = (cols_ + kSuper - 1) / kSuper;
    srows_ = (rows_ + kSuper - 1) / kSuper;
    super_max_.assign(static_cast<std::size_t>(scols_ * srows_), lowest);
    for (i64 by = 0; by < rows_; ++by)
      for (i64 bx = 0; bx < cols_; ++bx) {
        float& m = super_max_[static_cast<std::size_t>((by / kSuper) * scols_ + bx / kSuper)];
        m = std::max(m, max_[index(bx, by)]);
        highest_ = std::max(highest_, static_cast<double>(max_[index(bx, by)]));
      }
  }
  static constexpr i64 kSuper = 4;  // blocks per side of a super-block
  // The highest surface in the view (a bound: -infinity when it has no data at all).
  double highest() const { return highest_; }
  // The super-block holding a cell position, its maximum and the distance to its exit (as block/at/exit).
  bool super_block(double cx, double cy, i64& sx, i64& sy) const {
    sx = static_cast<i64>(std::floor((cx - static_cast<double>(x0_)) / (kBlock * kSuper)));
    sy = static_cast<i64>(std::floor((cy - static_cast<double>(y0_)) / (kBlock * kSuper)));
    return sx >= 0 && sy >= 0 && sx < scols_ && sy < srows_;
  }
  float super_at(i64 sx, i64 sy) const { return super_max_[static_cast<std::size_t>(sy * scols_ + sx)]; }
  double super_exit(double cx, double cy, i64 sx, i64 sy, double dx, double dy) const {
    return exit_of(cx, cy, static_cast<double>(x0_ + sx * kBlock * kSuper), static_cast<double>(y0_ + sy * kBlock * kSuper),
                   static_cast<double>(kBlock * kSuper), dx, dy);
  }
  // The block holding a cell position, or false outside the view.
  bool block(double cx, double cy, i64& bx, i64& by) const {
    bx = static_cast<i64>(std::floor((cx - static_cast<double>(x0_)) / kBlock));
    by = static_cast<i64>(std::floor((cy - static_cast<double>(y0_)) / kBlock));
    return bx >= 0 && by >= 0 && bx < cols_ && by < rows_;
  }
  float at(i64 bx, i64 by) const { return max_[index(bx, by)]; }
  // Distance, in units of the direction (dx, dy), from (cx, cy) to the exit of block (bx, by).
  double exit(double cx, double cy, i64 bx, i64 by, double dx, double dy) const {
    return exit_of(cx, cy, static_cast<double>(x0_ + bx * kBlock), static_cast<double>(y0_ + by * kBlock),
                   static_cast<double>(kBlock), dx, dy);
  }

 private:
  std::size_t index(i64 bx, i64 by) const { return static_cast<std::size_t>(by * cols_ + bx); }
  static double exit_of(double cx, double cy, double left, double top, double side, double dx, double dy) {
    double t = std::numeric_limits<double>::infinity();
    if (dx > 0) t = std::min(t, (left + side - cx) / dx);
    if (dx < 0) t = std::min(t, (left - cx) / dx);
    if (dy > 0) t = std::min(t, (top + side - cy) / dy);
    if (dy < 0) t = std::min(t, (top - cy) / dy);
    return std::max(t, 0.0);
  }
  i64 x0_ = 0, y0_ = 0, cols_ = 0, rows_ = 0, scols_ = 0, srows_ = 0;
  std::vector<float> max_, super_max_;
  double highest_ = -std::numeric_limits<double>::infinity();
};

// A pixel's ray from a RayLattice<N>: its N values (the first four the ray in
// DSM cells: top cx, top cy, bottom cx, bottom cy), and the ground
// displacement of the top point for a one-pixel step in x and in y (the
// detector's footprint, in cells per pixel).
template <int N = 4>
struct PixelRay {
  Eigen::Matrix<double, N, 1> cells;
  Eigen::Vector2d step_x, step_y;
};

// Where a position lies on one axis of a RayLattice: between nodes k0 and k1,
// at weight t of k1.
struct LatticeSpan {
  std::size_t k0 = 0, k1 = 0;
  double t = 0;
};

// The rays of one tile: exact on a lattice of every kSpacing-th pixel,
// bilinear in between (see the header comment). Nodes lie on multiples of
// kSpacing (and, for the image-anchored lattice, on the image's last column
// and row), so every tile interpolates between the same exact rays.
template <int N = 4>
class RayLattice {
 public:
  static_assert(N >= 4, "a node holds at least the ray in DSM cells");
  using Node = Eigen::Matrix<double, N, 1>;
  static constexpr i64 kSpacing = 8;  // pixels between exact rays
  // The exact ray of image point (x, y).
  using ExactRay = std::function<Node(double x, double y)>;

  // The nodes of one axis covering pixels [start, start + size) of an image
  // axis `extent` pixels long: the multiples of kSpacing from the one at or
  // before `start`, and a last node at or after start + size - 1 (a multiple
  // of kSpacing, or extent - 1 at the image's end). size >= 1.
  static std::vector<double> nodes(i64 start, i64 size, i64 extent) {
    std::vector<double> v;
    i64 p = start / kSpacing * kSpacing;
    for (; p < start + size - 1; p += kSpacing) v.push_back(static_cast<double>(p));
    v.push_back(static_cast<double>(std::min(p, extent - 1)));
    return v;
  }
  // The nodes of one axis covering the positions [lo, hi] (any real values):
  // the multiples of kSpacing from the one at or below lo to the first one
  // above hi. A position on a node is always interpolated in the cell that
  // starts there (locate's floor), so every tile, whatever its extent, uses
  // the same cell and the same rays for it.
  static std::vector<double> nodes_covering(double lo, double hi) {
    const auto first = static_cast<i64>(std::floor(lo / kSpacing));
    const auto last = static_cast<i64>(std::floor(hi / kSpacing)) + 1;
    std::vector<double> v;
    for (i64 k = first; k <= last; ++k) v.push_back(static_cast<double>(k * kSpacing));
    return v;
  }

  // The lattice of the pixels of `core` in an image of image_width x image_height.
  RayLattice(const Rect& core, i64 image_width, i64 image_height, const ExactRay& exact_ray)
      : RayLattice(nodes(core.x, core.width, image_width), nodes(core.y, core.height, image_height), exact_ray) {}
  // The lattice on the given nodes (ascending, kSpacing apart but for the last).
  RayLattice(std::vector<double> nx, std::vector<double> ny, const ExactRay& exact_ray)
      : nx_(std::move(nx)), ny_(std::move(ny)) {
    rays_.resize(nx_.size() * ny_.size());
    for (std::size_t j = 0; j < ny_.size(); ++j)
      for (std::size_t i = 0; i < nx_.size(); ++i) rays_[j * nx_.size() + i] = exact_ray(nx_[i], ny_[j]);
  }

  LatticeSpan locate_x(double x) const { return locate(nx_, x); }
  LatticeSpan locate_y(double y) const { return locate(ny_, y); }

  // The interpolated ray at (sx, sy) (from locate_x, locate_y).
  PixelRay<N> ray(const LatticeSpan& sx, const LatticeSpan& sy) const {
    const std::size_t w = nx_.size();
    const std::size_t i0 = sx.k0, i1 = sx.k1, j0 = sy.k0, j1 = sy.k1;
    const double tx = sx.t, ty = sy.t;
    PixelRay<N> r;
    r.cells = (1 - ty) * ((1 - tx) * rays_[j0 * w + i0] + tx * rays_[j0 * w + i1]) +
              ty * ((1 - tx) * rays_[j1 * w + i0] + tx * rays_[j1 * w + i1]);
    r.step_x = nx_.size() > 1 ? Eigen::Vector2d((rays_[j0 * w + i1] - rays_[j0 * w + i0]).template head<2>() / (nx_[i1] - nx_[i0]))
                              : Eigen::Vector2d::Zero();
    r.step_y = ny_.size() > 1 ? Eigen::Vector2d((rays_[j1 * w + i0] - rays_[j0 * w + i0]).template head<2>() / (ny_[j1] - ny_[j0]))
                              : Eigen::Vector2d::Zero();
    return r;
  }

 private:
  static LatticeSpan locate(const std::vector<double>& nodes, double p) {
    if (nodes.size() < 2) return {};
    LatticeSpan s;
    const double k = std::floor((p - nodes[0]) / kSpacing);
    s.k0 = k <= 0 ? 0 : std::min(static_cast<std::size_t>(k), nodes.size() - 2);
    s.k1 = s.k0 + 1;
    s.t = (p - nodes[s.k0]) / (nodes[s.k1] - nodes[s.k0]);
    return s;
  }

  std::vector<double> nx_, ny_;
  std::vector<Node> rays_;  // row-major over (ny_, nx_)
};

// How far around a sample without data a march looks for the valid cells
// whose height a hidden surface there could have (cells).
constexpr i64 kGapReach = 2;

// Where a ray meets the surface: its parameter s along the ray (0 at the top
// height, 1 at the bottom one), the cell position and the height; `gap` when
// the march met no data below the valid heights around it on its way (see
// the header comment).
struct SurfaceHit {
  double s = 1;
  double cx = 0, cy = 0, h = 0;
  bool gap = false;
  bool met() const { return s < 1.0; }
};

// The first crossing of the ray `cells` (top point at height h_top, bottom
// point at h_top - span) with the bilinear DSM surface, exact: the ray is
// walked cell patch by cell patch (a patch is the bilinear square between
// four cell centres), and along the piece of the ray over one patch the
// surface is a quadratic in the ray parameter, so the piece's first root is
// solved in closed form; no crossing is passed over, however thin (a roof
// corner the ray clips). The walk starts where the ray comes down to the
// view's highest surface, and super-blocks and blocks wholly below the ray
// are skipped (they hold no root); after each of these jumps the walk resumes
// at the entry of the patch it landed in. The result depends on the cells
// along the ray only, bit for bit, not on the DSM window or its blocks. A ray
// that never meets the surface ends at its bottom point (s = 1).
inline SurfaceHit march_to_surface(const Eigen::Vector4d& cells, const DsmSurface& dsm, const BlockMax& blocks,
                                   double h_top, double span) {
  const Eigen::Vector4d& r = cells;
  const double dx = r[2] - r[0], dy = r[3] - r[1];
  constexpr double inf = std::numeric_limits<double>::infinity();
  // The parameter at which the ray next crosses an integer line of one axis
  // after s (position p + s d): +infinity when it does not move on that axis.
  auto next_line = [](double p, double d, double s) {
    if (d == 0) return inf;
    const double at = p + s * d;
    const double step = d > 0 ? 1.0 : -1.0;
    const double line = d > 0 ? std::floor(at) + 1 : std::ceil(at) - 1;
    // Rounding may put `at` a hair short of the line just crossed: then the next one.
    const double t = (line - p) / d;
    return t > s ? t : (line + step - p) / d;
  };
  // The parameter at which the ray enters the patch holding the position at
  // s: the last integer line of either axis crossed at or before s (or 0),
  // by the same expression (line - p) / d the walk's next_line gives. A jump
  // (the start, a skip) lands anywhere in a patch, and where depends on the
  // DSM window (its blocks, its highest surface); the pieces after the first
  // start on lines whatever the window, and a crossing found in the first is
  // solved again from the patch's entry, so the hit is the same to the last
  // bit for every tiling.
  auto last_line = [](double p, double d, double s) {
    if (d == 0) return 0.0;
    double line = d > 0 ? std::floor(p + s * d) : std::ceil(p + s * d);
    const double step = d > 0 ? 1.0 : -1.0;
    while ((line + step - p) / d <= s) line += step;
    while ((line - p) / d > s) line -= step;
    return std::max(0.0, (line - p) / d);
  };
  auto patch_entry = [&](double s) { return std::max(last_line(r[0], dx, s), last_line(r[1], dy, s)); };
  bool gap = false;
  // The super-block and the block last found not skippable: the ray leaves
  // a block at one point, so from anywhere inside it the answer is the same
  // and is not asked again.
  i64 held_sx = -1, held_sy = -1, held_bx = -1, held_by = -1;
  // Above the view's highest surface the ray meets nothing (and no gap): start there.
  double s = std::clamp((h_top - blocks.highest()) / span, 0.0, 1.0);
  bool jumped = true;      // s is where a jump landed, not a patch's entry
  bool resolving = false;  // s went back to a patch's entry: solve that patch, no skip
  while (s < 1) {
    const double s_end = std::min({1.0, next_line(r[0], dx, s), next_line(r[1], dy, s)});
    const double s_mid = 0.5 * (s + s_end);
    const double mx = r[0] + s_mid * dx, my = r[1] + s_mid * dy;
    i64 bx, by;
    if (!resolving && blocks.super_block(mx, my, bx, by) && (bx != held_sx || by != held_sy)) {
      const double s_exit = std::min(1.0, s_mid + blocks.super_exit(mx, my, bx, by, dx, dy));
      if (s_exit > s_end && blocks.super_at(bx, by) < h_top - s_exit * span) {
        s = s_exit, jumped = true;
        continue;
      }
      held_sx = bx, held_sy = by;
    }
    if (!resolving && blocks.block(mx, my, bx, by) && (bx != held_bx || by != held_by)) {
      const double s_exit = std::min(1.0, s_mid + blocks.exit(mx, my, bx, by, dx, dy));
      if (s_exit > s_end && blocks.at(bx, by) < h_top - s_exit * span) {
        s = s_exit, jumped = true;
        continue;
      }
      held_bx = bx, held_by = by;
    }
    // The patch under the piece [s, s_end] and the surface along it:
    // z(t) = A + B t + C t^2 for s + t, t in [0, s_end - s].
    const i64 i = static_cast<i64>(std::floor(mx)), j = static_cast<i64>(std::floor(my));
    double z00, z10, z01, z11;
    dsm.corners(i, j, z00, z10, z01, z11);
    const double t1 = s_end - s;
    const double h_end = h_top - s_end * span;
    if (std::isnan(z00) || std::isnan(z10) || std::isnan(z01) || std::isnan(z11)) {
      if (h_end <= dsm.valid_max_around(r[0] + s_end * dx, r[1] + s_end * dy, kGapReach)) gap = true;
      s = s_end, jumped = resolving = false;
      continue;
    }
    // A bilinear patch lies within its corners: below the piece's lowest
    // point (its end) it holds no crossing.
    if (std::max(std::max(z00, z10), std::max(z01, z11)) < h_end) {
      s = s_end, jumped = resolving = false;
      continue;
    }
    const double u0 = r[0] + s * dx - static_cast<double>(i), v0 = r[1] + s * dy - static_cast<double>(j);
    const double e1 = z10 - z00, e2 = z01 - z00, e3 = z00 - z10 - z01 + z11;
    const double A = z00 + e1 * u0 + e2 * v0 + e3 * u0 * v0;
    const double B = e1 * dx + e2 * dy + e3 * (u0 * dy + v0 * dx);
    const double C = e3 * dx * dy;
    // Clearance g(t) = (h(s) - A) - (span + B) t - C t^2; the first t in
    // [0, t1] with g(t) <= 0.
    const double g0 = (h_top - s * span) - A, g1 = -(span + B), g2 = -C;
    double root = inf;
    if (g0 <= 0) {
      root = 0;
    } else if (std::abs(g2) < 1e-12 * (std::abs(g1) + 1e-300)) {
      if (g1 < 0) root = -g0 / g1;
    } else {
      const double disc = g1 * g1 - 4 * g2 * g0;
      if (disc >= 0) {
        // The two roots, without cancellation; the smaller non-negative one.
        const double q = -0.5 * (g1 + std::copysign(std::sqrt(disc), g1));
        const double ra = q / g2, rb = q != 0 ? g0 / q : inf;
        for (const double t : {ra, rb})
          if (t >= 0 && t < root) root = t;
      }
    }
    if (root <= t1) {
      if (jumped) {
        s = patch_entry(s), jumped = false, resolving = true;
        continue;
      }
      const double hit_s = s + root;
      return SurfaceHit{hit_s, r[0] + hit_s * dx, r[1] + hit_s * dy, h_top - hit_s * span, gap};
    }
    s = s_end, jumped = resolving = false;
  }
  return SurfaceHit{1.0, r[2], r[3], h_top - span, gap};
}

}  // namespace tessera::geometry
