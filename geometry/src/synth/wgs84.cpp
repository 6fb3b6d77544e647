#include "tessera/geometry/synth/wgs84.hpp"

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

}  // namespace tessera::geometry::synth
