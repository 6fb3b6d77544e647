#include "tessera/geometry/viewing.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "tessera/core/error.hpp"
#include "tessera/geometry/local_frame.hpp"

namespace tessera::geometry {

namespace {
constexpr double kRad = 180.0 / std::numbers::pi;
constexpr double kEarthRadius = 6371008.8;  // mean radius, for the off-nadir estimate
}  // namespace

void ViewingOptions::validate() const {
  if (!(lift_m > 0 && std::isfinite(lift_m))) fail_input("ViewingOptions.lift_m = ", lift_m, ": must be finite and > 0");
  if (!(orbit_altitude_m > 0 && std::isfinite(orbit_altitude_m)))
    fail_input("ViewingOptions.orbit_altitude_m = ", orbit_altitude_m, ": must be finite and > 0");
}

ViewDirection satellite_direction(const RpcModel& rpc, double lon, double lat, double h, const ViewingOptions& o) {
  o.validate();
  const Eigen::Vector2d p = rpc.project(lon, lat, h);
  const Localization up = localize(rpc, p.x(), p.y(), h + o.lift_m);
  if (!up.ok())
    fail_input("satellite_direction: localizing the ray of (", lon, ", ", lat, ", ", h, ") at ", h + o.lift_m,
               " m failed (", to_string(up.status), ")");
  const LocalFrame frame(lon, lat, h);
  ViewDirection v;
  v.enu = frame.to_enu(up.lon, up.lat, h + o.lift_m).normalized();
  double az = std::atan2(v.enu.x(), v.enu.y()) * kRad;
  if (az < 0) az += 360.0;
  v.azimuth_deg = az;
  v.elevation_deg = std::asin(std::clamp(v.enu.z(), -1.0, 1.0)) * kRad;
  v.zenith_deg = 90.0 - v.elevation_deg;
  // Sine rule in the triangle Earth centre - ground - satellite.
  const double s = kEarthRadius / (kEarthRadius + o.orbit_altitude_m) * std::sin(v.zenith_deg / kRad);
  v.off_nadir_deg = std::asin(std::clamp(s, -1.0, 1.0)) * kRad;
  return v;
}

double intersection_angle(const RpcModel& rpc1, const RpcModel& rpc2, double lon, double lat, double h,
                          const ViewingOptions& options) {
  const ViewDirection a = satellite_direction(rpc1, lon, lat, h, options);
  const ViewDirection b = satellite_direction(rpc2, lon, lat, h, options);
  return std::acos(std::clamp(a.enu.dot(b.enu), -1.0, 1.0)) * kRad;
}

}  // namespace tessera::geometry
