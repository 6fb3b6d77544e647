// The steps of Renderer::render_tile (render.hpp), one function each, so that
// each has its own test (tests/geometry/synth_render_test.cpp):
//
//   RayLattice        a tile's viewing rays: exact on a lattice of every 8th
//                     pixel, bilinear in between;
//   march_to_surface  the first crossing of a viewing ray with the DSM surface;
//   surface_normal    the DSM's unit normal at a point;
//   sunlit            the march from a surface point toward the sun (shadows);
//   seasonal_albedo   one surface sample's albedo on a date (season, cars);
//   sensor_radiance   what the detector receives from a shaded surface point;
//   sense             the sensor: DN, read and shot noise, quantization to
//                     11 bits with clamping.
//
// Conventions: DSM cell coordinates (x = column, y = row, running south; the
// centre of cell (0, 0) at (0, 0)), heights in metres above WGS84. The
// per-pixel steps are inline and allocate nothing: they run once per pixel
// (several times per pixel for the DSM lookups). Every step is a pure
// function of its arguments, which is what makes a rendered image independent
// of the tiling and of the thread count.
#pragma once

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <numbers>
#include <vector>

#include "tessera/core/image.hpp"
#include "tessera/geometry/synth/random.hpp"
#include "tessera/geometry/synth/render.hpp"
#include "tessera/geometry/synth/scene.hpp"

namespace tessera::geometry::synth::render_steps {

// Bilinear DSM lookup at cell coordinates, clamped to the view (the engine
// has replicated the raster's edge into it already). A view one cell wide or
// high degenerates to linear (or constant) interpolation.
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
};

// The maximum DSM height per kBlock x kBlock block of a view, each block grown
// by one cell (bilinear interpolation reaches into the neighbours): a ray or
// a sun march above a block's maximum cannot meet the surface inside it and
// skips the block. Blocks are anchored to the view's origin; the marches
// below land their skips on their own fixed steps, so their result does not
// depend on where the view (the tile's DSM window) starts.
class BlockMax {
 public:
  static constexpr i64 kBlock = 8;  // cells per side of a block

  explicit BlockMax(View<const float> v) : x0_(v.x0()), y0_(v.y0()) {
    cols_ = (v.width() + kBlock - 1) / kBlock;
    rows_ = (v.height() + kBlock - 1) / kBlock;
    max_.assign(static_cast<std::size_t>(cols_ * rows_), -std::numeric_limits<float>::infinity());
    for (i64 by = 0; by < rows_; ++by)
      for (i64 bx = 0; bx < cols_; ++bx) {
        float m = -std::numeric_limits<float>::infinity();
        const i64 ya = std::max(v.y0(), y0_ + by * kBlock - 1), yb = std::min(v.rect().bottom(), y0_ + (by + 1) * kBlock + 1);
        const i64 xa = std::max(v.x0(), x0_ + bx * kBlock - 1), xb = std::min(v.rect().right(), x0_ + (bx + 1) * kBlock + 1);
        for (i64 y = ya; y < yb; ++y)
          for (i64 x = xa; x < xb; ++x) m = std::max(m, v(x, y));
        max_[static_cast<std::size_t>(by * cols_ + bx)] = m;
      }
  }
  // The block holding a cell position, or false outside the view.
  bool block(double cx, double cy, i64& bx, i64& by) const {
    bx = static_cast<i64>(std::floor((cx - static_cast<double>(x0_)) / kBlock));
    by = static_cast<i64>(std::floor((cy - static_cast<double>(y0_)) / kBlock));
    return bx >= 0 && by >= 0 && bx < cols_ && by < rows_;
  }
  float at(i64 bx, i64 by) const { return max_[static_cast<std::size_t>(by * cols_ + bx)]; }
  // Distance, in units of the direction (dx, dy), from (cx, cy) to the exit of block (bx, by).
  double exit(double cx, double cy, i64 bx, i64 by, double dx, double dy) const {
    double t = std::numeric_limits<double>::infinity();
    const double left = static_cast<double>(x0_ + bx * kBlock), top = static_cast<double>(y0_ + by * kBlock);
    if (dx > 0) t = std::min(t, (left + kBlock - cx) / dx);
    if (dx < 0) t = std::min(t, (left - cx) / dx);
    if (dy > 0) t = std::min(t, (top + kBlock - cy) / dy);
    if (dy < 0) t = std::min(t, (top - cy) / dy);
    return std::max(t, 0.0);
  }

 private:
  i64 x0_ = 0, y0_ = 0, cols_ = 0, rows_ = 0;
  std::vector<float> max_;
};

// A pixel's viewing ray in DSM cells: where it crosses the renderer's top
// height and its bottom height, and the ground displacement of a one-pixel
// step in x and in y (the detector's footprint).
struct PixelRay {
  Eigen::Vector4d cells;           // (top cx, top cy, bottom cx, bottom cy)
  Eigen::Vector2d step_x, step_y;  // cells per pixel, of the top point
};

// Where a pixel lies on one axis of a RayLattice: between nodes k0 and k1,
// at weight t of k1.
struct LatticeSpan {
  std::size_t k0 = 0, k1 = 0;
  double t = 0;
};

// The viewing rays of one tile. The exact rays (camera localization, a Newton
// iteration per height) are computed only on a lattice of every kSpacing-th
// pixel and interpolated bilinearly in between: the pixel-to-ray map is smooth
// (the interpolation error is below 1e-5 m). The lattice is anchored to the
// image, with nodes on multiples of kSpacing and on the image's last column
// and row, so every tile interpolates between the same exact rays: results do
// not depend on the tiling.
class RayLattice {
 public:
  static constexpr i64 kSpacing = 8;  // pixels between exact rays
  // The exact ray of image point (x, y): (top cx, top cy, bottom cx, bottom cy).
  using ExactRay = std::function<Eigen::Vector4d(double x, double y)>;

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

  // The lattice of the pixels of `core` in an image of image_width x image_height.
  RayLattice(const Rect& core, i64 image_width, i64 image_height, const ExactRay& exact_ray)
      : nx_(nodes(core.x, core.width, image_width)), ny_(nodes(core.y, core.height, image_height)) {
    rays_.resize(nx_.size() * ny_.size());
    for (std::size_t j = 0; j < ny_.size(); ++j)
      for (std::size_t i = 0; i < nx_.size(); ++i) rays_[j * nx_.size() + i] = exact_ray(nx_[i], ny_[j]);
  }

  LatticeSpan locate_x(i64 x) const { return locate(nx_, x); }
  LatticeSpan locate_y(i64 y) const { return locate(ny_, y); }

  // The interpolated ray of the pixel at (sx, sy) (from locate_x, locate_y).
  PixelRay ray(const LatticeSpan& sx, const LatticeSpan& sy) const {
    const std::size_t w = nx_.size();
    const std::size_t i0 = sx.k0, i1 = sx.k1, j0 = sy.k0, j1 = sy.k1;
    const double tx = sx.t, ty = sy.t;
    PixelRay r;
    r.cells = (1 - ty) * ((1 - tx) * rays_[j0 * w + i0] + tx * rays_[j0 * w + i1]) +
              ty * ((1 - tx) * rays_[j1 * w + i0] + tx * rays_[j1 * w + i1]);
    r.step_x = nx_.size() > 1 ? Eigen::Vector2d((rays_[j0 * w + i1] - rays_[j0 * w + i0]).head<2>() / (nx_[i1] - nx_[i0]))
                              : Eigen::Vector2d::Zero();
    r.step_y = ny_.size() > 1 ? Eigen::Vector2d((rays_[j1 * w + i0] - rays_[j0 * w + i0]).head<2>() / (ny_[j1] - ny_[j0]))
                              : Eigen::Vector2d::Zero();
    return r;
  }

 private:
  static LatticeSpan locate(const std::vector<double>& nodes, i64 p) {
    if (nodes.size() < 2) return {};
    LatticeSpan s;
    s.k0 = std::min(static_cast<std::size_t>((static_cast<double>(p) - nodes[0]) / kSpacing), nodes.size() - 2);
    s.k1 = s.k0 + 1;
    s.t = (static_cast<double>(p) - nodes[s.k0]) / (nodes[s.k1] - nodes[s.k0]);
    return s;
  }

  std::vector<double> nx_, ny_;
  std::vector<Eigen::Vector4d> rays_;  // row-major over (ny_, nx_)
};

// Where a viewing ray meets the surface: its parameter s along the ray (0 at
// the top height, 1 at the bottom one), the cell position and the height.
struct SurfaceHit {
  double s = 1;
  double cx = 0, cy = 0, h = 0;
};

// The first crossing of the ray `cells` (top point at height h_top, bottom
// point at h_top - span) with the bilinear DSM surface. The ray is tested at
// the fixed steps s_k = k * ds, ds = half a cell of horizontal travel (or the
// whole ray if it travels less than half a cell); steps inside blocks wholly
// below the ray are skipped to the last step before the block's exit, so the
// steps tested (and the result) are the same whatever the DSM window. The
// first step below the surface is refined by 14 bisections (to 1/16384 of a
// step). A ray that never meets the surface ends at its bottom point (s = 1).
inline SurfaceHit march_to_surface(const Eigen::Vector4d& cells, const DsmSurface& dsm, const BlockMax& blocks,
                                   double h_top, double span) {
  const Eigen::Vector4d& r = cells;
  const double dx = r[2] - r[0], dy = r[3] - r[1];
  const double length = std::hypot(dx, dy);
  const double ds = std::min(1.0, 0.5 / std::max(length, 1e-12));
  const i64 steps = static_cast<i64>(std::ceil(1.0 / ds));
  auto step_s = [&](i64 k) { return std::min(1.0, static_cast<double>(k) * ds); };
  double hit_s = 1;
  for (i64 k = 0; k < steps;) {
    const double s = step_s(k);
    const double cx = r[0] + s * dx, cy = r[1] + s * dy;
    i64 bx, by;
    if (length > 0 && blocks.block(cx, cy, bx, by)) {
      const double s_exit = std::min(1.0, s + blocks.exit(cx, cy, bx, by, dx, dy));
      const i64 k_exit = static_cast<i64>(std::floor(s_exit / ds));
      if (k_exit > k && blocks.at(bx, by) < h_top - s_exit * span) {
        k = k_exit;
        continue;
      }
    }
    const double s_next = step_s(k + 1);
    const double f_next = (h_top - s_next * span) - dsm(r[0] + s_next * dx, r[1] + s_next * dy);
    if (f_next <= 0) {
      double lo = s, hi = s_next;  // f(lo) > 0 >= f(hi)
      for (int it = 0; it < 14; ++it) {
        const double mid = 0.5 * (lo + hi);
        if ((h_top - mid * span) - dsm(r[0] + mid * dx, r[1] + mid * dy) > 0) lo = mid; else hi = mid;
      }
      hit_s = hi;
      break;
    }
    ++k;
  }
  return SurfaceHit{hit_s, r[0] + hit_s * dx, r[1] + hit_s * dy, h_top - hit_s * span};
}

// The DSM's unit upward normal at (cx, cy) in the grid's (east, north, up)
// axes, from central differences half a cell either side; gsd in metres per
// cell. Cell y runs south, hence the sign of the north slope.
inline Eigen::Vector3d surface_normal(const DsmSurface& dsm, double cx, double cy, double gsd) {
  const double dz_de = (dsm(cx + 0.5, cy) - dsm(cx - 0.5, cy)) / gsd;
  const double dz_dn = -(dsm(cx, cy + 0.5) - dsm(cx, cy - 0.5)) / gsd;
  Eigen::Vector3d n(-dz_de, -dz_dn, 1.0);
  n.normalize();
  return n;
}

// One step toward the sun along its horizontal direction: the cell offsets of
// one cell of horizontal travel, and the metres the line of sight rises over it.
struct SunStep {
  double dx = 0, dy = 0, rise = 0;
};

// The SunStep of the unit sun direction (east, north, up) in the grid's axes
// on a grid of gsd metres per cell. The sun must not be at the zenith.
inline SunStep sun_step(double sun_e, double sun_n, double sun_u, double gsd) {
  const double horizontal = std::hypot(sun_e, sun_n);
  return SunStep{sun_e / horizontal, -sun_n / horizontal, gsd * sun_u / horizontal};
}

// Whether the surface point (cx, cy) at height h sees the sun: the line
// toward the sun, starting 5 cm above the point, is marched at t_k = 0.75 +
// 0.5 k cells (the first step clears the point's own cell) until it rises
// above h_top, the highest surface; any DSM height above it on the way casts
// a shadow. Steps in blocks wholly below the line are skipped, the skips
// landing on a step, so the result does not depend on the DSM window.
inline bool sunlit(const DsmSurface& dsm, const BlockMax& blocks, double cx, double cy, double h, const SunStep& sun,
                   double h_top) {
  for (i64 k = 0;;) {
    const double t = 0.75 + 0.5 * static_cast<double>(k);
    const double sx = cx + t * sun.dx, sy = cy + t * sun.dy, sh = h + 0.05 + t * sun.rise;
    if (sh > h_top) return true;
    i64 bx, by;
    if (blocks.block(sx, sy, bx, by) && blocks.at(bx, by) < sh) {
      const double t_exit = t + blocks.exit(sx, sy, bx, by, sun.dx, sun.dy);
      const i64 k_exit = static_cast<i64>(std::ceil((t_exit - 0.75) / 0.5));
      if (k_exit > k) {
        k = k_exit;
        continue;
      }
    }
    if (dsm(sx, sy) > sh) return false;
    ++k;
  }
}

// Car tones in the panchromatic band: black, dark, grey, red, silver, white.
inline constexpr float kCarAlbedo[] = {0.04f, 0.08f, 0.2f, 0.16f, 0.42f, 0.65f};

// The albedo of one surface sample on the date of day number date_key (days
// since 1970-01-01): leaves and grass (the sample's vegetation share) are up
// to 60% brighter leaf-off (leaf_on = 0) than leaf-on (1); a parking stall
// holds a car on that date with probability car_occupancy (a hash of stall
// and date, so cars come and go between dates), the car drawn in one of six
// tones inside the stall's painted lines, with a dark windscreen.
inline double seasonal_albedo(const SurfaceSample& surface, double leaf_on, std::int64_t date_key,
                              double car_occupancy) {
  double a = surface.albedo * (1.0 + 0.6 * (1.0 - leaf_on) * surface.vegetation);
  if (surface.parking_stall >= 0) {
    const std::uint64_t h = hash_coords(0xca5, surface.parking_stall, date_key);
    if (to_unit(h) < car_occupancy && surface.stall_u > 0.4f && surface.stall_u < 2.2f && surface.stall_v > 0.5f &&
        surface.stall_v < 5.0f) {
      a = kCarAlbedo[mix64(h) % 6];
      if (surface.stall_v > 1.7f && surface.stall_v < 2.4f) a = 0.05;  // windscreen
    }
  }
  return a;
}

// The radiance reaching the detector from a surface point of this albedo, in
// units where a unit-albedo surface facing the sun gives 1: direct sun times
// cos_i when lit, plus the sky's diffuse light, sky_fraction of the direct
// normal irradiance, times the share of the sky the normal sees ((1 + n_z) / 2).
inline double sensor_radiance(double albedo, double cos_i, bool lit, double normal_z, double sky_fraction) {
  const double sky = sky_fraction * 0.5 * (1.0 + normal_z);
  return albedo * ((lit ? cos_i : 0.0) + sky) / (1.0 + sky_fraction);
}

// A quantized pixel and whether it saturated (its rounded value reached 2047).
struct SensedPixel {
  std::uint16_t dn = 0;
  bool saturated = false;
};

// The sensor at pixel (x, y): DN = dn_per_reflectance x radiance + path
// radiance, plus Gaussian noise of variance read_noise^2 + DN / electrons_per_dn
// (read and shot noise), a counter-based draw of (noise_seed, x, y) so that
// tiles and threads do not change it; rounded to the nearest integer and
// clamped to the 11-bit range [0, 2047].
inline SensedPixel sense(double radiance, const RenderOptions& options, i64 x, i64 y) {
  const double dn = options.dn_per_reflectance * radiance + options.path_radiance_dn;
  const double sigma =
      std::sqrt(options.read_noise_dn * options.read_noise_dn + std::max(dn, 0.0) / options.electrons_per_dn);
  const double u1 = 1.0 - hash_uniform(options.noise_seed, x, y, 1), u2 = hash_uniform(options.noise_seed, x, y, 2);
  const double noisy = dn + sigma * std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
  const double q = std::round(noisy);
  return SensedPixel{static_cast<std::uint16_t>(std::clamp(q, 0.0, 2047.0)), q >= 2047};
}

}  // namespace tessera::geometry::synth::render_steps
