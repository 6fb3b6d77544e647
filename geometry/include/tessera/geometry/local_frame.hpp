// LocalFrame: a local East-North-Up (ENU) metric frame tangent to the WGS84
// ellipsoid at an origin (lon0, lat0, h0).
//
// Conversions are exact (geodetic -> ECEF -> rotation), not approximations:
// to_enu(from_enu(p)) == p to ~1e-9 m within tens of kilometres. ENU is the
// metric frame in which affine cameras are expressed (affine.hpp) and in which
// viewing directions are measured (viewing.hpp).
//
// Conventions: lon, lat in degrees, h in metres above the WGS84 ellipsoid;
// E, N, U in metres; E points east, N north, U along the ellipsoid normal.
#pragma once

#include <Eigen/Core>

namespace tessera::geometry {

// WGS84 geodetic (lon deg, lat deg, h m) -> ECEF (m), and back (iterative,
// converged to below 1e-10 m for |h| < 1e5 m).
Eigen::Vector3d geodetic_to_ecef(double lon, double lat, double h);
Eigen::Vector3d ecef_to_geodetic(const Eigen::Vector3d& ecef);  // (lon, lat, h)

class LocalFrame {
 public:
  LocalFrame() : LocalFrame(0, 0, 0) {}
  LocalFrame(double lon0, double lat0, double h0);

  Eigen::Vector3d to_enu(double lon, double lat, double h) const;
  Eigen::Vector3d to_enu(const Eigen::Vector3d& lonlath) const { return to_enu(lonlath[0], lonlath[1], lonlath[2]); }
  Eigen::Vector3d to_geodetic(const Eigen::Vector3d& enu) const;  // (lon, lat, h)
  // d(lon, lat, h)/d(E, N, U) at the origin (deg/m, deg/m, m/m).
  Eigen::Matrix3d geodetic_per_enu_at_origin() const;
  // Rotation taking ECEF directions to ENU directions.
  const Eigen::Matrix3d& ecef_to_enu_rotation() const { return rotation_; }

  double lon0() const { return origin_[0]; }
  double lat0() const { return origin_[1]; }
  double h0() const { return origin_[2]; }

 private:
  Eigen::Vector3d origin_;       // lon, lat, h
  Eigen::Vector3d origin_ecef_;
  Eigen::Matrix3d rotation_;     // ECEF -> ENU
};

}  // namespace tessera::geometry
