#include "tessera/geometry/synth/render.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <sstream>
#include <vector>

#include "tessera/core/error.hpp"
#include "tessera/geometry/synth/random.hpp"

namespace tessera::geometry::synth {
namespace {
constexpr double kPi = std::numbers::pi;
constexpr double kDeg = kPi / 180.0;
constexpr i64 kBlock = 8;      // cells per side of a max-height block
constexpr i64 kLattice = 8;    // pixels between exactly computed rays

// Days from 1970-01-01 of a civil date (Howard Hinnant's algorithm).
std::int64_t days_from_civil(std::int64_t y, unsigned m, unsigned d) {
  y -= m <= 2;
  const std::int64_t era = (y >= 0 ? y : y - 399) / 400;
  const auto yoe = static_cast<unsigned>(y - era * 400);
  const unsigned doy = (153 * (m > 2 ? m - 3 : m + 9) + 2) / 5 + d - 1;
  const unsigned doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
  return era * 146097 + static_cast<std::int64_t>(doe) - 719468;
}

bool leap(int y) { return (y % 4 == 0 && y % 100 != 0) || y % 400 == 0; }

// Bilinear DSM lookup at cell coordinates, clamped to the view (the engine
// replicated the raster's edge into it already).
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

// Max DSM height per kBlock x kBlock block of the window, each block grown by
// one cell (bilinear interpolation reaches into the neighbours).
struct BlockMax {
  i64 x0 = 0, y0 = 0, cols = 0, rows = 0;
  std::vector<float> max;
  explicit BlockMax(View<const float> v) : x0(v.x0()), y0(v.y0()) {
    cols = (v.width() + kBlock - 1) / kBlock;
    rows = (v.height() + kBlock - 1) / kBlock;
    max.assign(static_cast<std::size_t>(cols * rows), -std::numeric_limits<float>::infinity());
    for (i64 by = 0; by < rows; ++by)
      for (i64 bx = 0; bx < cols; ++bx) {
        float m = -std::numeric_limits<float>::infinity();
        const i64 ya = std::max(v.y0(), y0 + by * kBlock - 1), yb = std::min(v.rect().bottom(), y0 + (by + 1) * kBlock + 1);
        const i64 xa = std::max(v.x0(), x0 + bx * kBlock - 1), xb = std::min(v.rect().right(), x0 + (bx + 1) * kBlock + 1);
        for (i64 y = ya; y < yb; ++y)
          for (i64 x = xa; x < xb; ++x) m = std::max(m, v(x, y));
        max[static_cast<std::size_t>(by * cols + bx)] = m;
      }
  }
  // Block of a cell position, or false outside the window.
  bool block(double cx, double cy, i64& bx, i64& by) const {
    bx = static_cast<i64>(std::floor((cx - static_cast<double>(x0)) / kBlock));
    by = static_cast<i64>(std::floor((cy - static_cast<double>(y0)) / kBlock));
    return bx >= 0 && by >= 0 && bx < cols && by < rows;
  }
  float at(i64 bx, i64 by) const { return max[static_cast<std::size_t>(by * cols + bx)]; }
  // Distance along unit-free direction (dx, dy) from (cx, cy) to the block's exit.
  double exit(double cx, double cy, i64 bx, i64 by, double dx, double dy) const {
    double t = std::numeric_limits<double>::infinity();
    const double left = static_cast<double>(x0 + bx * kBlock), top = static_cast<double>(y0 + by * kBlock);
    if (dx > 0) t = std::min(t, (left + kBlock - cx) / dx);
    if (dx < 0) t = std::min(t, (left - cx) / dx);
    if (dy > 0) t = std::min(t, (top + kBlock - cy) / dy);
    if (dy < 0) t = std::min(t, (top - cy) / dy);
    return std::max(t, 0.0);
  }
};

// Car tones in the panchromatic band: black, dark, grey, red, silver, white.
constexpr float kCarAlbedo[] = {0.04f, 0.08f, 0.2f, 0.16f, 0.42f, 0.65f};
}  // namespace

std::string DateTime::validate() const {
  std::ostringstream e;
  static constexpr int days[] = {31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31};
  if (year < 1990 || year > 2100 || month < 1 || month > 12)
    e << "date " << year << "-" << month << " must have a year in [1990, 2100] and a month in [1, 12]";
  else if (day < 1 || day > days[month - 1] + (month == 2 && leap(year) ? 1 : 0))
    e << "day " << day << " does not exist in " << year << "-" << month;
  else if (!(hour_utc >= 0 && hour_utc < 24))
    e << "hour_utc " << hour_utc << " must lie in [0, 24)";
  return e.str();
}

double DateTime::days_since_epoch() const {
  return static_cast<double>(days_from_civil(year, static_cast<unsigned>(month), static_cast<unsigned>(day))) +
         hour_utc / 24.0;
}

int DateTime::day_of_year() const {
  return static_cast<int>(days_from_civil(year, static_cast<unsigned>(month), static_cast<unsigned>(day)) -
                          days_from_civil(year, 1, 1)) + 1;
}

std::string DateTime::iso8601() const {
  const double seconds_total = hour_utc * 3600.0;
  const int h = static_cast<int>(seconds_total / 3600.0);
  const int m = static_cast<int>((seconds_total - h * 3600.0) / 60.0);
  const double s = seconds_total - h * 3600.0 - m * 60.0;
  char buf[64];
  std::snprintf(buf, sizeof buf, "%04d-%02d-%02dT%02d:%02d:%09.6fZ", year, month, day, h, m, s);
  return buf;
}

SunPosition sun_position(const DateTime& when, double lon_deg, double lat_deg) {
  if (const std::string e = when.validate(); !e.empty()) fail_input("sun position: ", e);
  const double days_in_year = leap(when.year) ? 366.0 : 365.0;
  const double g = 2.0 * kPi / days_in_year * (when.day_of_year() - 1 + (when.hour_utc - 12.0) / 24.0);
  const double eqtime = 229.18 * (0.000075 + 0.001868 * std::cos(g) - 0.032077 * std::sin(g) -
                                  0.014615 * std::cos(2 * g) - 0.040849 * std::sin(2 * g));
  const double decl = 0.006918 - 0.399912 * std::cos(g) + 0.070257 * std::sin(g) - 0.006758 * std::cos(2 * g) +
                      0.000907 * std::sin(2 * g) - 0.002697 * std::cos(3 * g) + 0.00148 * std::sin(3 * g);
  const double true_solar_minutes = when.hour_utc * 60.0 + eqtime + 4.0 * lon_deg;
  const double hour_angle = (true_solar_minutes / 4.0 - 180.0) * kDeg;
  const double lat = lat_deg * kDeg;
  const double cos_zenith =
      std::clamp(std::sin(lat) * std::sin(decl) + std::cos(lat) * std::cos(decl) * std::cos(hour_angle), -1.0, 1.0);
  SunPosition s;
  s.elevation_deg = 90.0 - std::acos(cos_zenith) / kDeg;
  double az = std::atan2(std::sin(hour_angle), std::cos(hour_angle) * std::sin(lat) - std::tan(decl) * std::cos(lat)) /
                  kDeg + 180.0;
  s.azimuth_deg = std::fmod(az + 360.0, 360.0);
  // Earth-Sun distance from the mean anomaly (AU).
  const double mean_anomaly = 2.0 * kPi * (when.days_since_epoch() - 10957.5 - 2.5) / 365.2596;  // from J2000 perihelion
  s.earth_sun_distance_au = 1.00014 - 0.01671 * std::cos(mean_anomaly) - 0.00014 * std::cos(2 * mean_anomaly);
  return s;
}

std::string RenderOptions::validate() const {
  std::ostringstream e;
  if (const std::string w = when.validate(); !w.empty())
    e << w;
  else if (!(sky_fraction >= 0 && sky_fraction <= 2))
    e << "sky_fraction " << sky_fraction << " must lie in [0, 2]";
  else if (!(dn_per_reflectance > 0 && dn_per_reflectance <= 1e5))
    e << "dn_per_reflectance " << dn_per_reflectance << " must lie in (0, 100000]";
  else if (!(path_radiance_dn >= 0 && path_radiance_dn < 2047))
    e << "path_radiance_dn " << path_radiance_dn << " must lie in [0, 2047)";
  else if (!(read_noise_dn >= 0 && read_noise_dn <= 100))
    e << "read_noise_dn " << read_noise_dn << " must lie in [0, 100]";
  else if (!(electrons_per_dn > 0))
    e << "electrons_per_dn " << electrons_per_dn << " must be positive";
  else if (!(car_occupancy >= 0 && car_occupancy <= 1))
    e << "car_occupancy " << car_occupancy << " must lie in [0, 1]";
  return e.str();
}

std::string RenderSummary::brief() const {
  char buf[320];
  std::snprintf(buf, sizeof buf,
                "rendered %lld pixels (sun az %.1f el %.1f deg, leaf-on %.2f): %.1f%% shadowed, %.2f%% saturated; %s",
                static_cast<long long>(pixels), sun.azimuth_deg, sun.elevation_deg, leaf_on,
                pixels ? 100.0 * static_cast<double>(shadowed) / static_cast<double>(pixels) : 0.0,
                pixels ? 100.0 * static_cast<double>(saturated) / static_cast<double>(pixels) : 0.0,
                stream.brief().c_str());
  return buf;
}

Renderer::Renderer(const Scene& scene, const PushbroomCamera& camera, const RenderOptions& options)
    : scene_(scene), camera_(camera), options_(options) {
  if (const std::string e = options.validate(); !e.empty()) fail_input("render options: ", e);
  const SceneOptions& so = scene.options();
  sun_ = sun_position(options.when, so.centre_lon_deg, so.centre_lat_deg);
  if (sun_.elevation_deg < 5.0)
    fail_input("render: the sun is ", sun_.elevation_deg, " deg above the horizon at ", options.when.iso8601(),
               "; acquisitions need at least 5 deg");
  // Seasons: leaf-on peaks mid-July in the north, mid-January in the south.
  const double peak = so.centre_lat_deg >= 0 ? 196.0 : 15.0;
  leaf_on_ = 0.5 + 0.5 * std::cos(2.0 * kPi * (options.when.day_of_year() - peak) / 365.25);

  // The sun direction in the grid's axes: true north sits at grid azimuth
  // `convergence` (the UTM meridian convergence).
  const Eigen::Matrix2d j = scene.projection().jacobian(so.centre_lon_deg, so.centre_lat_deg);
  const double convergence = std::atan2(j(0, 1), j(1, 1));
  const double az = sun_.azimuth_deg * kDeg + convergence, el = sun_.elevation_deg * kDeg;
  sun_e_ = std::sin(az) * std::cos(el);
  sun_n_ = std::cos(az) * std::cos(el);
  sun_u_ = std::sin(el);
  h_top_ = scene.summary().surface_max_m + 0.5;
  h_bottom_ = scene.summary().ground_min_m - 0.5;

}

Rect Renderer::dsm_window(const Rect& r) const {
  double x0 = std::numeric_limits<double>::infinity(), y0 = x0, x1 = -x0, y1 = -x0;
  const i64 steps = 8;
  for (i64 i = 0; i <= steps; ++i) {
    const double fx = static_cast<double>(r.x) + static_cast<double>(r.width - 1) * static_cast<double>(i) / steps;
    const double fy = static_cast<double>(r.y) + static_cast<double>(r.height - 1) * static_cast<double>(i) / steps;
    for (const auto& [x, y] : {std::pair{fx, double(r.y)}, std::pair{fx, double(r.bottom() - 1)},
                               std::pair{double(r.x), fy}, std::pair{double(r.right() - 1), fy}})
      for (double h : {h_top_, h_bottom_}) {
        const Geodetic g = camera_.localize(x, y, h);
        const Eigen::Vector2d en = scene_.projection().to_grid(g.lon_deg, g.lat_deg);
        const Eigen::Vector2d c = scene_.grid_to_cell(en.x(), en.y());
        x0 = std::min(x0, c.x()), x1 = std::max(x1, c.x()), y0 = std::min(y0, c.y()), y1 = std::max(y1, c.y());
      }
  }
  // Shadows reach at most (h_top - h_bottom) / tan(elevation) toward the sun.
  const double horizontal = std::hypot(sun_e_, sun_n_);
  const double reach = (h_top_ - h_bottom_) / (sun_u_ / horizontal) / scene_.gsd();
  const double dx = sun_e_ / horizontal * reach, dy = -sun_n_ / horizontal * reach;
  x0 += std::min(dx, 0.0), x1 += std::max(dx, 0.0), y0 += std::min(dy, 0.0), y1 += std::max(dy, 0.0);
  const i64 ix0 = static_cast<i64>(std::floor(x0)) - 3, iy0 = static_cast<i64>(std::floor(y0)) - 3;
  const i64 ix1 = static_cast<i64>(std::ceil(x1)) + 4, iy1 = static_cast<i64>(std::ceil(y1)) + 4;
  return Rect{ix0, iy0, ix1 - ix0, iy1 - iy0};
}

Renderer::Counts Renderer::render_tile(View<const float> dsm_view, View<std::uint16_t> image) const {
  const Rect core = image.rect();
  const DsmSurface dsm{dsm_view};
  const BlockMax blocks(dsm_view);
  const double gsd = scene_.gsd();

  // Exact rays on a lattice anchored to the image (nodes on multiples of
  // kLattice and on the last column/row), so every tile interpolates the same
  // rays: results do not depend on the tiling.
  auto nodes = [](i64 start, i64 size, i64 extent) {
    std::vector<double> v;
    i64 p = start / kLattice * kLattice;
    for (; p < start + size - 1; p += kLattice) v.push_back(static_cast<double>(p));
    v.push_back(static_cast<double>(std::min(p, extent - 1)));
    return v;
  };
  const std::vector<double> nx = nodes(core.x, core.width, camera_.width());
  const std::vector<double> ny = nodes(core.y, core.height, camera_.height());
  std::vector<Eigen::Vector4d> ray(nx.size() * ny.size());  // (top cx, top cy, bottom cx, bottom cy)
  for (std::size_t j = 0; j < ny.size(); ++j)
    for (std::size_t i = 0; i < nx.size(); ++i) {
      Eigen::Vector4d r;
      for (int k = 0; k < 2; ++k) {
        const Geodetic g = camera_.localize(nx[i], ny[j], k == 0 ? h_top_ : h_bottom_);
        const Eigen::Vector2d en = scene_.projection().to_grid(g.lon_deg, g.lat_deg);
        r.segment<2>(2 * k) = scene_.grid_to_cell(en.x(), en.y());
      }
      ray[j * nx.size() + i] = r;
    }

  const double horizontal_sun = std::hypot(sun_e_, sun_n_);
  const double sun_dx = sun_e_ / horizontal_sun, sun_dy = -sun_n_ / horizontal_sun;  // per cell, in cell axes
  const double sun_rise = gsd * sun_u_ / horizontal_sun;                          // metres per cell
  const std::int64_t date_key = static_cast<std::int64_t>(std::floor(options_.when.days_since_epoch()));
  const double span = h_top_ - h_bottom_;
  i64 shadowed = 0, saturated = 0;

  // The lattice cell holding a pixel and its interpolation weight.
  auto locate = [](const std::vector<double>& nodes, i64 p, std::size_t& k0, std::size_t& k1, double& t) {
    if (nodes.size() < 2) {
      k0 = k1 = 0, t = 0;
      return;
    }
    k0 = std::min(static_cast<std::size_t>((static_cast<double>(p) - nodes[0]) / kLattice), nodes.size() - 2);
    k1 = k0 + 1;
    t = (static_cast<double>(p) - nodes[k0]) / (nodes[k1] - nodes[k0]);
  };
  const std::size_t w = nx.size();
  for (i64 y = core.y; y < core.bottom(); ++y) {
    std::size_t j0, j1;
    double ty;
    locate(ny, y, j0, j1, ty);
    for (i64 x = core.x; x < core.right(); ++x) {
      std::size_t i0, i1;
      double tx;
      locate(nx, x, i0, i1, tx);
      const Eigen::Vector4d r = (1 - ty) * ((1 - tx) * ray[j0 * w + i0] + tx * ray[j0 * w + i1]) +
                                ty * ((1 - tx) * ray[j1 * w + i0] + tx * ray[j1 * w + i1]);
      // Ground displacement (cells) of one pixel step in x and in y.
      const Eigen::Vector2d step_x =
          nx.size() > 1 ? Eigen::Vector2d((ray[j0 * w + i1] - ray[j0 * w + i0]).head<2>() / (nx[i1] - nx[i0]))
                        : Eigen::Vector2d::Zero();
      const Eigen::Vector2d step_y =
          ny.size() > 1 ? Eigen::Vector2d((ray[j1 * w + i0] - ray[j0 * w + i0]).head<2>() / (ny[j1] - ny[j0]))
                        : Eigen::Vector2d::Zero();
      const double dx = r[2] - r[0], dy = r[3] - r[1];
      const double length = std::hypot(dx, dy);
      const double ds = std::min(1.0, 0.5 / std::max(length, 1e-12));

      // March down the ray: s in [0, 1] from the top height to the bottom one,
      // testing the fixed steps s_k = k * ds. Blocks wholly below the ray are
      // skipped to the last step before their exit, so the steps tested (and
      // the result) are the same whatever the tile's DSM window.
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
          if (k_exit > k && blocks.at(bx, by) < h_top_ - s_exit * span) {
            k = k_exit;
            continue;
          }
        }
        const double s_next = step_s(k + 1);
        const double f_next = (h_top_ - s_next * span) - dsm(r[0] + s_next * dx, r[1] + s_next * dy);
        if (f_next <= 0) {
          double lo = s, hi = s_next;  // f(lo) > 0 >= f(hi)
          for (int it = 0; it < 14; ++it) {  // to 1/16384 of a half-cell step
            const double mid = 0.5 * (lo + hi);
            if ((h_top_ - mid * span) - dsm(r[0] + mid * dx, r[1] + mid * dy) > 0) lo = mid; else hi = mid;
          }
          hit_s = hi;
          break;
        }
        ++k;
      }
      const double cx = r[0] + hit_s * dx, cy = r[1] + hit_s * dy;
      const double hit_h = h_top_ - hit_s * span;

      // Surface normal from the DSM (cell y runs south).
      const double dz_de = (dsm(cx + 0.5, cy) - dsm(cx - 0.5, cy)) / gsd;
      const double dz_dn = -(dsm(cx, cy + 0.5) - dsm(cx, cy - 0.5)) / gsd;
      Eigen::Vector3d n(-dz_de, -dz_dn, 1.0);
      n.normalize();
      const double cos_i = n.x() * sun_e_ + n.y() * sun_n_ + n.z() * sun_u_;

      // Shadow: march toward the sun until above every surface.
      bool lit = cos_i > 0;
      if (lit) {
        // Steps t_k = 0.75 + 0.5 k cells; skips land on a step (as above).
        for (i64 k = 0;;) {
          const double t = 0.75 + 0.5 * static_cast<double>(k);
          const double sx = cx + t * sun_dx, sy = cy + t * sun_dy, sh = hit_h + 0.05 + t * sun_rise;
          if (sh > h_top_) break;
          i64 bx, by;
          if (blocks.block(sx, sy, bx, by) && blocks.at(bx, by) < sh) {
            const double t_exit = t + blocks.exit(sx, sy, bx, by, sun_dx, sun_dy);
            const i64 k_exit = static_cast<i64>(std::ceil((t_exit - 0.75) / 0.5));
            if (k_exit > k) {
              k = k_exit;
              continue;
            }
          }
          if (dsm(sx, sy) > sh) {
            lit = false;
            break;
          }
          ++k;
        }
      }
      if (!lit) ++shadowed;

      // Albedo at the hit, with season and cars.
      // The detector integrates the albedo over its footprint: 2 x 2 samples
      // at +-1/4 pixel, displaced along the ground footprint of a pixel step
      // (the viewing rays of neighbouring pixels are parallel to 1e-6).
      double albedo = 0;
      for (int sub = 0; sub < 4; ++sub) {
        const double ox = (sub & 1) ? 0.25 : -0.25, oy = (sub & 2) ? 0.25 : -0.25;
        const Eigen::Vector2d en = scene_.cell_to_grid(cx + ox * step_x.x() + oy * step_y.x(),
                                                       cy + ox * step_x.y() + oy * step_y.y());
        const SurfaceSample surface = scene_.sample(en.x(), en.y());
        double a = surface.albedo * (1.0 + 0.6 * (1.0 - leaf_on_) * surface.vegetation);
        if (surface.parking_stall >= 0) {
          const std::uint64_t h = hash_coords(0xca5, surface.parking_stall, date_key);
          if (to_unit(h) < options_.car_occupancy && surface.stall_u > 0.4f && surface.stall_u < 2.2f &&
              surface.stall_v > 0.5f && surface.stall_v < 5.0f) {
            a = kCarAlbedo[mix64(h) % 6];
            if (surface.stall_v > 1.7f && surface.stall_v < 2.4f) a = 0.05;  // windscreen
          }
        }
        albedo += 0.25 * a;
      }
      const double sky = options_.sky_fraction * 0.5 * (1.0 + n.z());
      const double radiance = albedo * ((lit ? cos_i : 0.0) + sky) / (1.0 + options_.sky_fraction);
      const double dn = options_.dn_per_reflectance * radiance + options_.path_radiance_dn;
      const double sigma = std::sqrt(options_.read_noise_dn * options_.read_noise_dn +
                                     std::max(dn, 0.0) / options_.electrons_per_dn);
      const double u1 = 1.0 - hash_uniform(options_.noise_seed, x, y, 1), u2 = hash_uniform(options_.noise_seed, x, y, 2);
      const double noisy = dn + sigma * std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * kPi * u2);
      const double q = std::round(noisy);
      if (q >= 2047) ++saturated;
      image(x, y) = static_cast<std::uint16_t>(std::clamp(q, 0.0, 2047.0));
    }
  }
  return Counts{shadowed, saturated};
}

RenderSummary render_image(const Scene& scene, const RasterSource& dsm, const PushbroomCamera& camera,
                           const RenderOptions& options, RasterSink& out, const StreamOptions& stream_options) {
  const RasterInfo info = out.info();
  if (info.type != PixelType::U16 || info.width != camera.width() || info.height != camera.height())
    fail_input("render: output '", out.describe(), "' must be UInt16 of ", camera.width(), " x ", camera.height(),
               " pixels, it is ", pixel_type_name(info.type), " of ", info.width, " x ", info.height);
  const RasterInfo dsm_info = dsm.info();
  if (dsm_info.width != scene.width() || dsm_info.height != scene.height())
    fail_input("render: DSM '", dsm.describe(), "' must cover the scene grid (", scene.width(), " x ", scene.height(),
               "), it is ", dsm_info.width, " x ", dsm_info.height);
  const Renderer renderer(scene, camera, options);
  // Every pixel is rendered from its own ray (the ray lattice is anchored to
  // the image): any tile size gives the same image.
  const Kernel<Renderer::Counts> kernel{
      .spec = {.name = "synth_render",
               .inputs = {{.name = "dsm", .window = Window::Planned}},
               .outputs = {{.name = "image", .type = PixelType::U16}},
               // Per tile: the block-max grid and the ray lattice (a few hundred KiB for 500 px tiles).
               .tile_bytes = 2LL << 20,
               .min_tile = 16},
      .plan = [&renderer](const PlanContext& p) { return TilePlan{.windows = {renderer.dsm_window(p.tile.core)}}; },
      .run = [&renderer](const auto&, const TileInputs& in, const TileOutputs& out) {
        return renderer.render_tile(in.get<float>(0), out.get<std::uint16_t>(0));
      }};
  const auto result = stream(kernel, {&dsm}, {&out}, stream_options);
  RenderSummary summary;
  summary.stream = result.stream;
  summary.sun = renderer.sun();
  summary.leaf_on = renderer.leaf_on();
  summary.pixels = camera.width() * camera.height();
  summary.shadowed = result.summary.shadowed;
  summary.saturated = result.summary.saturated;
  return summary;
}

}  // namespace tessera::geometry::synth
