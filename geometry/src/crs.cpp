#include "tessera/geometry/crs.hpp"

#include <Eigen/LU>

#include <algorithm>
#include <cmath>
#include <numbers>

#include "tessera/core/error.hpp"

namespace tessera::geometry {

namespace {
constexpr double kDeg = std::numbers::pi / 180.0;

void check_latitude(double lat_deg) {
  if (!(lat_deg >= -90.0 && lat_deg <= 90.0)) fail_input("latitude ", lat_deg, " deg is outside [-90, 90]");
}
}  // namespace

UtmZone utm_zone_for(double lon, double lat) {
  if (!std::isfinite(lon) || !std::isfinite(lat)) fail_input("utm_zone_for: point (", lon, ", ", lat, ") is not finite");
  if (lat < -80.0 || lat > 84.0)
    fail_input("utm_zone_for: latitude ", lat, " is outside the UTM range [-80, 84] degrees");
  const double l = lon - 360.0 * std::floor((lon + 180.0) / 360.0);  // to [-180, 180)
  int zone = std::clamp(static_cast<int>(std::floor((l + 180.0) / 6.0)) + 1, 1, 60);
  if (lat >= 56.0 && lat < 64.0 && l >= 3.0 && l < 12.0) zone = 32;  // band V: south-west Norway
  if (lat >= 72.0) {                                                 // band X: Svalbard
    if (l >= 0.0 && l < 9.0) zone = 31;
    else if (l >= 9.0 && l < 21.0) zone = 33;
    else if (l >= 21.0 && l < 33.0) zone = 35;
    else if (l >= 33.0 && l < 42.0) zone = 37;
  }
  return UtmZone{zone, lat >= 0.0};
}

UtmZone utm_zone_from_epsg(int epsg) {
  if (epsg > 32600 && epsg <= 32660) return UtmZone{epsg - 32600, true};
  if (epsg > 32700 && epsg <= 32760) return UtmZone{epsg - 32700, false};
  fail_input("EPSG:", epsg, " is not a WGS84 UTM zone (32601..32660 or 32701..32760)");
}

UtmProjection::UtmProjection(UtmZone zone) : zone_(zone) {
  if (zone.number < 1 || zone.number > 60) fail_input("UTM zone ", zone.number, " is outside 1..60");
  lon0_rad_ = zone.central_meridian_deg() * kDeg;
  constexpr double a = 6378137.0, f = 1.0 / 298.257223563;  // WGS84
  const double n = f / (2.0 - f);
  n_ = n;
  const double n2 = n * n, n3 = n2 * n, n4 = n2 * n2;
  const double A = a / (1.0 + n) * (1.0 + n2 / 4.0 + n4 / 64.0);
  k0A_ = 0.9996 * A;
  alpha_[0] = n / 2.0 - 2.0 * n2 / 3.0 + 5.0 * n3 / 16.0 + 41.0 * n4 / 180.0;
  alpha_[1] = 13.0 * n2 / 48.0 - 3.0 * n3 / 5.0 + 557.0 * n4 / 1440.0;
  alpha_[2] = 61.0 * n3 / 240.0 - 103.0 * n4 / 140.0;
  alpha_[3] = 49561.0 * n4 / 161280.0;
}

Eigen::Vector2d UtmProjection::to_grid(double lon_deg, double lat_deg) const {
  check_latitude(lat_deg);
  const double lat = lat_deg * kDeg;
  const double dlon = lon_deg * kDeg - lon0_rad_;
  const double c = 2.0 * std::sqrt(n_) / (1.0 + n_);  // the eccentricity
  const double sp = std::sin(lat);
  // Conformal latitude through t = tan(chi).
  const double t = std::sinh(std::atanh(sp) - c * std::atanh(c * sp));
  const double xi_p = std::atan2(t, std::cos(dlon));
  const double eta_p = std::atanh(std::sin(dlon) / std::sqrt(1.0 + t * t));
  double xi = xi_p, eta = eta_p;
  for (int j = 1; j <= 4; ++j) {
    xi += alpha_[j - 1] * std::sin(2.0 * j * xi_p) * std::cosh(2.0 * j * eta_p);
    eta += alpha_[j - 1] * std::cos(2.0 * j * xi_p) * std::sinh(2.0 * j * eta_p);
  }
  return {500000.0 + k0A_ * eta, (zone_.north ? 0.0 : 10000000.0) + k0A_ * xi};
}

Eigen::Matrix2d UtmProjection::jacobian(double lon_deg, double lat_deg) const {
  // Central differences: the map is analytic and the step (1e-6 deg ~ 0.1 m)
  // keeps truncation and rounding errors both near 1e-9 relative.
  const double h = 1e-6;
  Eigen::Matrix2d j;
  j.col(0) = (to_grid(lon_deg + h, lat_deg) - to_grid(lon_deg - h, lat_deg)) / (2 * h);
  j.col(1) = (to_grid(lon_deg, lat_deg + h) - to_grid(lon_deg, lat_deg - h)) / (2 * h);
  return j;
}

LocalUtmModel UtmProjection::local_model(double lon, double lat) const {
  // Central differences on a 3 x 3 stencil of 1e-3 degrees (~100 m): the
  // series is analytic, so truncation is ~1e-9 relative, and rounding in
  // the second differences (~1e-5 m per degree^2) is ~1e-10 m at 300 m.
  const double s = 1e-3;
  LocalUtmModel m;
  m.lon0 = lon, m.lat0 = lat;
  m.grid0 = to_grid(lon, lat);
  const Eigen::Vector2d east = to_grid(lon + s, lat), west = to_grid(lon - s, lat);
  const Eigen::Vector2d north = to_grid(lon, lat + s), south = to_grid(lon, lat - s);
  const Eigen::Vector2d ne = to_grid(lon + s, lat + s), nw = to_grid(lon - s, lat + s);
  const Eigen::Vector2d se = to_grid(lon + s, lat - s), sw = to_grid(lon - s, lat - s);
  m.jacobian.col(0) = (east - west) / (2 * s);
  m.jacobian.col(1) = (north - south) / (2 * s);
  const Eigen::Vector2d d_ll = (east - 2 * m.grid0 + west) / (s * s);
  const Eigen::Vector2d d_pp = (north - 2 * m.grid0 + south) / (s * s);
  const Eigen::Vector2d d_lp = (ne - nw - se + sw) / (4 * s * s);
  m.hessian_e << d_ll.x(), d_lp.x(), d_lp.x(), d_pp.x();
  m.hessian_n << d_ll.y(), d_lp.y(), d_lp.y(), d_pp.y();
  return m;
}

Eigen::Vector2d UtmProjection::to_geodetic(double easting, double northing) const {
  if (!std::isfinite(easting) || !std::isfinite(northing))
    fail_input("UTM ", zone_.name(), ": grid point (", easting, ", ", northing, ") is not finite");
  // A spherical first guess, then Newton on the forward series: the inverse is
  // then consistent with to_grid() to the nanometre.
  const double x = (easting - 500000.0) / k0A_;
  const double y = (northing - (zone_.north ? 0.0 : 10000000.0)) / k0A_;
  double lat = std::asin(std::clamp(std::sin(y) / std::cosh(x), -1.0, 1.0)) / kDeg;
  double lon = (lon0_rad_ + std::atan2(std::sinh(x), std::cos(y))) / kDeg;
  const Eigen::Vector2d target(easting, northing);
  for (int i = 0; i < 30; ++i) {
    const Eigen::Vector2d r = target - to_grid(lon, lat);
    const Eigen::Vector2d step = jacobian(lon, lat).lu().solve(r);
    lon += step.x();
    lat = std::clamp(lat + step.y(), -90.0, 90.0);
    if (r.norm() < 1e-10) break;
  }
  return {lon, lat};
}

void UtmProjection::to_grid(std::span<double> x, std::span<double> y) const {
  if (x.size() != y.size())
    fail_input("UTM ", zone_.name(), " to_grid: x and y must have the same size (", x.size(), " vs ", y.size(), ")");
  for (std::size_t i = 0; i < x.size(); ++i) {
    if (!(y[i] >= -90.0 && y[i] <= 90.0))
      fail_input("UTM ", zone_.name(), " to_grid: point ", i, " of ", x.size(), " has latitude ", y[i],
                 " deg, outside [-90, 90]");
    const Eigen::Vector2d en = to_grid(x[i], y[i]);
    x[i] = en.x(), y[i] = en.y();
  }
}

void UtmProjection::to_geodetic(std::span<double> x, std::span<double> y) const {
  if (x.size() != y.size())
    fail_input("UTM ", zone_.name(), " to_geodetic: x and y must have the same size (", x.size(), " vs ", y.size(),
               ")");
  for (std::size_t i = 0; i < x.size(); ++i) {
    if (!std::isfinite(x[i]) || !std::isfinite(y[i]))
      fail_input("UTM ", zone_.name(), " to_geodetic: point ", i, " of ", x.size(), " (", x[i], ", ", y[i],
                 ") is not finite");
    const Eigen::Vector2d ll = to_geodetic(x[i], y[i]);
    x[i] = ll.x(), y[i] = ll.y();
  }
}

}  // namespace tessera::geometry
