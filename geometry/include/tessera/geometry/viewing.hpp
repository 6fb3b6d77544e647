// Viewing geometry from RPC cameras: where the satellite is seen from a
// ground point, and the intersection (convergence) angle of two views.
//
// The line of sight at ground point G is the viewing ray of G's image point:
// G' = localize(project(G), h + lift) is a point of the same ray higher up,
// and the unit vector from G to G' in the local ENU frame at G points to the
// satellite. From it:
//   azimuth    clockwise from north, degrees in [0, 360);
//   elevation  above the local horizon, degrees;
//   zenith     90 - elevation (the incidence angle at the ground);
//   off-nadir  the angle at the satellite between nadir and the line of
//              sight, estimated for a spherical Earth and a nominal orbit
//              altitude (the RPC does not record the orbit).
// The intersection angle of two views is the angle between their lines of
// sight at the same ground point.
//
// Failure modes: localization failures and invalid options throw InputError
// naming the ground point.
#pragma once

#include <Eigen/Core>

#include "tessera/geometry/rpc.hpp"

namespace tessera::geometry {

struct ViewingOptions {
  double lift_m = 500.0;              // height step along the ray (> 0)
  double orbit_altitude_m = 694000;   // nominal altitude for off-nadir (Pleiades ~694 km, WorldView-3 ~617 km)
  void validate() const;
};

struct ViewDirection {
  Eigen::Vector3d enu = Eigen::Vector3d::Zero();  // unit vector ground -> satellite
  double azimuth_deg = 0;
  double elevation_deg = 0;
  double zenith_deg = 0;
  double off_nadir_deg = 0;
};

ViewDirection satellite_direction(const RpcModel& rpc, double lon, double lat, double h,
                                  const ViewingOptions& options = {});

// Angle in degrees between the lines of sight of two cameras at a ground point.
double intersection_angle(const RpcModel& rpc1, const RpcModel& rpc2, double lon, double lat, double h,
                          const ViewingOptions& options = {});

}  // namespace tessera::geometry
