#include "tessera/geometry/local_frame.hpp"

#include <cmath>
#include <numbers>

namespace tessera::geometry {

namespace {
constexpr double kA = 6378137.0;                 // WGS84 semi-major axis (m)
constexpr double kF = 1.0 / 298.257223563;       // flattening
constexpr double kE2 = kF * (2.0 - kF);          // first eccentricity squared
constexpr double kDeg = std::numbers::pi / 180.0;
}  // namespace

Eigen::Vector3d geodetic_to_ecef(double lon, double lat, double h) {
  const double l = lon * kDeg, p = lat * kDeg;
  const double s = std::sin(p), c = std::cos(p);
  const double n = kA / std::sqrt(1.0 - kE2 * s * s);  // prime vertical radius
  return {(n + h) * c * std::cos(l), (n + h) * c * std::sin(l), (n * (1.0 - kE2) + h) * s};
}

Eigen::Vector3d ecef_to_geodetic(const Eigen::Vector3d& e) {
  const double lon = std::atan2(e.y(), e.x());
  const double r = std::hypot(e.x(), e.y());
  // Fixed-point iteration on latitude (Bowring's start); converges to machine
  // precision in a few steps near the Earth's surface.
  double lat = std::atan2(e.z(), r * (1.0 - kE2));
  double h = 0;
  for (int i = 0; i < 10; ++i) {
    const double s = std::sin(lat);
    const double n = kA / std::sqrt(1.0 - kE2 * s * s);
    h = r / std::cos(lat) - n;
    const double next = std::atan2(e.z(), r * (1.0 - kE2 * n / (n + h)));
    if (std::abs(next - lat) < 1e-15) {
      lat = next;
      break;
    }
    lat = next;
  }
  const double s = std::sin(lat);
  const double n = kA / std::sqrt(1.0 - kE2 * s * s);
  // Height from the better-conditioned formula for the latitude at hand.
  h = std::abs(lat) < std::numbers::pi / 4 ? r / std::cos(lat) - n : e.z() / s - n * (1.0 - kE2);
  return {lon / kDeg, lat / kDeg, h};
}

LocalFrame::LocalFrame(double lon0, double lat0, double h0) : origin_(lon0, lat0, h0) {
  origin_ecef_ = geodetic_to_ecef(lon0, lat0, h0);
  const double l = lon0 * kDeg, p = lat0 * kDeg;
  const double sl = std::sin(l), cl = std::cos(l), sp = std::sin(p), cp = std::cos(p);
  rotation_ << -sl, cl, 0,         //
      -sp * cl, -sp * sl, cp,      //
      cp * cl, cp * sl, sp;
}

Eigen::Vector3d LocalFrame::to_enu(double lon, double lat, double h) const {
  return rotation_ * (geodetic_to_ecef(lon, lat, h) - origin_ecef_);
}

Eigen::Vector3d LocalFrame::to_geodetic(const Eigen::Vector3d& enu) const {
  return ecef_to_geodetic(origin_ecef_ + rotation_.transpose() * enu);
}

Eigen::Matrix3d LocalFrame::geodetic_per_enu_at_origin() const {
  const double p = origin_[1] * kDeg, s = std::sin(p);
  const double w = std::sqrt(1.0 - kE2 * s * s);
  const double n = kA / w;                          // prime vertical radius
  const double m = kA * (1.0 - kE2) / (w * w * w);  // meridian radius
  const double h = origin_[2];
  Eigen::Matrix3d d = Eigen::Matrix3d::Zero();
  d(0, 0) = 1.0 / ((n + h) * std::cos(p)) / kDeg;  // dlon/dE
  d(1, 1) = 1.0 / (m + h) / kDeg;                  // dlat/dN
  d(2, 2) = 1.0;                                   // dh/dU
  return d;
}

}  // namespace tessera::geometry
