// The steps of Renderer::render_tile (render.hpp), one function each, so that
// each has its own test (tests/geometry/synth_render_test.cpp):
//
//   (the rays and the march to the surface are geometry/ray_march.hpp's
//   RayLattice and march_to_surface, shared with the ground truth from LiDAR)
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
#include <limits>
#include <numbers>
#include <vector>

#include "tessera/core/image.hpp"
#include "tessera/geometry/ray_march.hpp"
#include "tessera/geometry/synth/random.hpp"
#include "tessera/geometry/synth/render.hpp"
#include "tessera/geometry/synth/scene.hpp"

namespace tessera::geometry::synth::render_steps {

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
