#include "tessera/geometry/synth/wgs84.hpp"

#include <Eigen/LU>

#include <algorithm>
#include <cmath>
#include <numbers>

#include "tessera/core/error.hpp"

namespace tessera::geometry::synth {
namespace {
constexpr double kDeg = std::numbers::pi / 180.0;

void check_latitude(double lat_deg) {
  if (!(lat_deg >= -90.0 && lat_deg <= 90.0))
    fail_input("latitude ", lat_deg, " deg is outside [-90, 90]");
}
}  // namespace

Eigen::Vector3d geodetic_to_ecef(const Geodetic& g) {
  check_latitude(g.lat_deg);
  const double lat = g.lat_deg * kDeg, lon = g.lon_deg * kDeg;
  const double s = std::sin(lat), c = std::cos(lat);
  const double n = wgs84::semi_major / std::sqrt(1.0 - wgs84::e2 * s * s);
  return {(n + g.height) * c * std::cos(lon), (n + g.height) * c * std::sin(lon),
          (n * (1.0 - wgs84::e2) + g.height) * s};
}

Geodetic ecef_to_geodetic(const Eigen::Vector3d& p) {
  const double a = wgs84::semi_major, e2 = wgs84::e2;
  const double rho = std::hypot(p.x(), p.y());
  // Fixed-point iteration on the latitude; it contracts by a factor ~e2 per
  // step for heights far below the Earth radius and still converges at orbit
  // heights, so a handful of steps reach double precision.
  double lat = std::atan2(p.z(), rho * (1.0 - e2));
  for (int i = 0; i < 20; ++i) {
    const double s = std::sin(lat);
    const double n = a / std::sqrt(1.0 - e2 * s * s);
    const double next = std::atan2(p.z() + e2 * n * s, rho);
    const bool done = std::abs(next - lat) < 1e-15;
    lat = next;
    if (done) break;
  }
  const double s = std::sin(lat), c = std::cos(lat);
  // This form of the height is well conditioned at every latitude.
  const double h = rho * c + p.z() * s - a * std::sqrt(1.0 - e2 * s * s);
  return {std::atan2(p.y(), p.x()) / kDeg, lat / kDeg, h};
}

Eigen::Matrix3d enu_basis(double lon_deg, double lat_deg) {
  check_latitude(lat_deg);
  const double lat = lat_deg * kDeg, lon = lon_deg * kDeg;
  const double sl = std::sin(lon), cl = std::cos(lon), sp = std::sin(lat), cp = std::cos(lat);
  Eigen::Matrix3d m;
  m.col(0) = Eigen::Vector3d(-sl, cl, 0);
  m.col(1) = Eigen::Vector3d(-sp * cl, -sp * sl, cp);
  m.col(2) = Eigen::Vector3d(cp * cl, cp * sl, sp);
  return m;
}

Eigen::Vector3d ellipsoid_normal(double lon_deg, double lat_deg) { return enu_basis(lon_deg, lat_deg).col(2); }

UtmZone utm_zone_of(double lon_deg, double lat_deg) {
  check_latitude(lat_deg);
  double lon = std::fmod(lon_deg + 180.0, 360.0);
  if (lon < 0) lon += 360.0;
  int number = static_cast<int>(std::floor(lon / 6.0)) + 1;
  if (number > 60) number = 60;
  return UtmZone{number, lat_deg >= 0};
}

UtmProjection::UtmProjection(UtmZone zone) : zone_(zone) {
  if (zone.number < 1 || zone.number > 60) fail_input("UTM zone ", zone.number, " is outside 1..60");
  lon0_rad_ = zone.central_meridian_deg() * kDeg;
  const double f = wgs84::flattening;
  const double n = f / (2.0 - f);
  n_ = n;
  const double n2 = n * n, n3 = n2 * n, n4 = n2 * n2;
  const double A = wgs84::semi_major / (1.0 + n) * (1.0 + n2 / 4.0 + n4 / 64.0);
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
  const double c = 2.0 * std::sqrt(n_) / (1.0 + n_);
  const double sp = std::sin(lat);
  // Conformal latitude through t = tan(chi) (Karney 2011, eq. 7-9).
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

Eigen::Vector2d UtmProjection::to_geodetic(double easting, double northing) const {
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

}  // namespace tessera::geometry::synth
