#include "tessera/geometry/synth/render.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>
#include <vector>

#include "tessera/core/error.hpp"
#include "tessera/geometry/synth/random.hpp"
#include "tessera/geometry/synth/render_steps.hpp"

namespace tessera::geometry::synth {
namespace {
constexpr double kPi = std::numbers::pi;
constexpr double kDeg = kPi / 180.0;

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

}  // namespace

void DateTime::validate() const {
  static constexpr int days[] = {31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31};
  if (year < 1990 || year > 2100) fail_input("date option year = ", year, ": must lie in [1990, 2100]");
  if (month < 1 || month > 12) fail_input("date option month = ", month, ": must lie in [1, 12]");
  const int last = days[month - 1] + (month == 2 && leap(year) ? 1 : 0);
  if (day < 1 || day > last)
    fail_input("date option day = ", day, ": must lie in [1, ", last, "] in ", year, "-", month < 10 ? "0" : "", month);
  if (!(hour_utc >= 0 && hour_utc < 24)) fail_input("date option hour_utc = ", hour_utc, ": must lie in [0, 24) h");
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
  when.validate();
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

void RenderOptions::validate() const {
  when.validate();
  const char* what = "render option ";
  if (!(sky_fraction >= 0 && sky_fraction <= 2))
    fail_input(what, "sky_fraction = ", sky_fraction, ": must lie in [0, 2]");
  if (!(dn_per_reflectance > 0 && dn_per_reflectance <= 1e5))
    fail_input(what, "dn_per_reflectance = ", dn_per_reflectance, ": must lie in (0, 100000] DN");
  if (!(path_radiance_dn >= 0 && path_radiance_dn < 2047))
    fail_input(what, "path_radiance_dn = ", path_radiance_dn, ": must lie in [0, 2047) DN");
  if (!(read_noise_dn >= 0 && read_noise_dn <= 100))
    fail_input(what, "read_noise_dn = ", read_noise_dn, ": must lie in [0, 100] DN");
  if (!(electrons_per_dn > 0)) fail_input(what, "electrons_per_dn = ", electrons_per_dn, ": must be > 0");
  if (!(car_occupancy >= 0 && car_occupancy <= 1))
    fail_input(what, "car_occupancy = ", car_occupancy, ": must lie in [0, 1]");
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
  options.validate();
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
                               std::pair{double(r.x), fy}, std::pair{double(r.right() - 1), fy}}) {
      const Eigen::Vector4d ray = exact_ray(x, y);
      for (const int k : {0, 2}) {  // the top point, then the bottom one
        x0 = std::min(x0, ray[k]), x1 = std::max(x1, ray[k]);
        y0 = std::min(y0, ray[k + 1]), y1 = std::max(y1, ray[k + 1]);
      }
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

Eigen::Vector4d Renderer::exact_ray(double x, double y) const {
  Eigen::Vector4d r;
  for (int k = 0; k < 2; ++k) {
    const Geodetic g = camera_.localize(x, y, k == 0 ? h_top_ : h_bottom_);
    const Eigen::Vector2d en = scene_.projection().to_grid(g.lon_deg, g.lat_deg);
    r.segment<2>(2 * k) = scene_.grid_to_cell(en.x(), en.y());
  }
  return r;
}

double Renderer::footprint_albedo(double cx, double cy, const Eigen::Vector2d& step_x, const Eigen::Vector2d& step_y,
                                  std::int64_t date_key) const {
  // The detector integrates the albedo over its footprint: 2 x 2 samples at
  // +-1/4 pixel, displaced along the ground footprint of a pixel step (the
  // viewing rays of neighbouring pixels are parallel to 1e-6, so the top
  // point's steps hold at the hit too).
  double albedo = 0;
  for (int sub = 0; sub < 4; ++sub) {
    const double ox = (sub & 1) ? 0.25 : -0.25, oy = (sub & 2) ? 0.25 : -0.25;
    const Eigen::Vector2d en =
        scene_.cell_to_grid(cx + ox * step_x.x() + oy * step_y.x(), cy + ox * step_x.y() + oy * step_y.y());
    albedo += 0.25 * render_steps::seasonal_albedo(scene_.sample(en.x(), en.y()), leaf_on_, date_key,
                                                   options_.car_occupancy);
  }
  return albedo;
}

Renderer::Counts Renderer::render_tile(View<const float> dsm_view, View<std::uint16_t> image,
                                      const SurfacePoints* points) const {
  namespace rs = render_steps;
  const Rect core = image.rect();
  const DsmSurface dsm{dsm_view};
  const BlockMax blocks(dsm_view);
  const RayLattice<> lattice(core, camera_.width(), camera_.height(),
                               [this](double x, double y) { return exact_ray(x, y); });
  const rs::SunStep sun = rs::sun_step(sun_e_, sun_n_, sun_u_, scene_.gsd());
  const std::int64_t date_key = static_cast<std::int64_t>(std::floor(options_.when.days_since_epoch()));
  const double span = h_top_ - h_bottom_;
  Counts counts;
  for (i64 y = core.y; y < core.bottom(); ++y) {
    const LatticeSpan row = lattice.locate_y(y);
    for (i64 x = core.x; x < core.right(); ++x) {
      const PixelRay<> ray = lattice.ray(lattice.locate_x(x), row);
      const SurfaceHit hit = march_to_surface(ray.cells, dsm, blocks, h_top_, span);
      const Eigen::Vector3d n = rs::surface_normal(dsm, hit.cx, hit.cy, scene_.gsd());
      const double cos_i = n.x() * sun_e_ + n.y() * sun_n_ + n.z() * sun_u_;
      const bool lit = cos_i > 0 && rs::sunlit(dsm, blocks, hit.cx, hit.cy, hit.h, sun, h_top_);
      if (!lit) ++counts.shadowed;
      const double albedo = footprint_albedo(hit.cx, hit.cy, ray.step_x, ray.step_y, date_key);
      const rs::SensedPixel pixel =
          rs::sense(rs::sensor_radiance(albedo, cos_i, lit, n.z(), options_.sky_fraction), options_, x, y);
      if (pixel.saturated) ++counts.saturated;
      image(x, y) = pixel.dn;
      if (points) {
        // A ray that ends at its bottom point met no surface (the bottom lies below the lowest ground).
        const bool met = hit.met();
        const Eigen::Vector2d en = scene_.cell_to_grid(hit.cx, hit.cy);
        const double nan = std::numeric_limits<double>::quiet_NaN();
        points->easting(x, y) = met ? en.x() : nan;
        points->northing(x, y) = met ? en.y() : nan;
        points->height(x, y) = met ? hit.h : nan;
      }
    }
  }
  return counts;
}

RenderSummary render_image(const Scene& scene, const RasterSource& dsm, const PushbroomCamera& camera,
                           const RenderOptions& options, RasterSink& out, const StreamOptions& stream_options,
                           RasterSink* points) {
  const RasterInfo info = out.info();
  if (info.type != PixelType::U16 || info.width != camera.width() || info.height != camera.height())
    fail_input("render: output '", out.describe(), "' must be UInt16 of ", camera.width(), " x ", camera.height(),
               " pixels, it is ", pixel_type_name(info.type), " of ", info.width, " x ", info.height);
  if (points) {
    const RasterInfo p = points->info();
    if (p.type != PixelType::F64 || p.bands != 3 || p.width != camera.width() || p.height != camera.height())
      fail_input("render: points output '", points->describe(), "' must be Float64 with 3 bands of ", camera.width(),
                 " x ", camera.height(), " pixels, it is ", pixel_type_name(p.type), " with ", p.bands, " bands of ",
                 p.width, " x ", p.height);
  }
  const RasterInfo dsm_info = dsm.info();
  if (dsm_info.width != scene.width() || dsm_info.height != scene.height())
    fail_input("render: DSM '", dsm.describe(), "' must cover the scene grid (", scene.width(), " x ", scene.height(),
               "), it is ", dsm_info.width, " x ", dsm_info.height);
  const Renderer renderer(scene, camera, options);
  // Every pixel is rendered from its own ray (the ray lattice is anchored to
  // the image): any tile size gives the same image.
  std::vector<OutputPort> ports{{.name = "image", .type = PixelType::U16}};
  if (points) ports.push_back({.name = "points", .type = PixelType::F64, .bands = 3});
  const Kernel<Renderer::Counts> kernel{
      .spec = {.name = "synth_render",
               .inputs = {{.name = "dsm", .window = Window::Planned}},
               .outputs = ports,
               // Per tile: the block-max grid and the ray lattice (a few hundred KiB for 500 px tiles).
               .tile_bytes = 2LL << 20,
               .min_tile = 16},
      .plan = [&renderer](const PlanContext& p) { return TilePlan{.windows = {renderer.dsm_window(p.tile.core)}}; },
      .run = [&renderer](const auto&, const TileInputs& in, const TileOutputs& out) {
        if (out.ports() < 2) return renderer.render_tile(in.get<float>(0), out.get<std::uint16_t>(0));
        const Renderer::SurfacePoints p{out.get<double>(1, 0), out.get<double>(1, 1), out.get<double>(1, 2)};
        return renderer.render_tile(in.get<float>(0), out.get<std::uint16_t>(0), &p);
      }};
  std::vector<RasterSink*> sinks{&out};
  if (points) sinks.push_back(points);
  const auto result = stream(kernel, {&dsm}, sinks, stream_options);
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
