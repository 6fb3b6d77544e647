// WGS84 geodesy for the synthetic AOI generator: geodetic <-> ECEF and the
// local east-north-up frame. Map coordinates (UTM) are geometry/crs.hpp's.
//
// Conventions:
//  * Geodetic coordinates are longitude and latitude in degrees (east and
//    north positive) and height in metres above the WGS84 ellipsoid.
//  * ECEF is the Earth-centred, Earth-fixed frame in metres (x towards
//    (0 E, 0 N), z towards the north pole).
//  * ENU at a point: columns of enu_basis() are the unit east, north and up
//    vectors there, expressed in ECEF.
//
// Accuracy: ecef_to_geodetic inverts geodetic_to_ecef to better than 1e-9 m
// anywhere from the ground to orbit heights (synth_wgs84_test).
//
// Failure modes: a latitude outside [-90, 90] is an InputError.
#pragma once

#include <Eigen/Core>

namespace tessera::geometry::synth {

struct Geodetic {
  double lon_deg = 0;
  double lat_deg = 0;
  double height = 0;  // metres above the WGS84 ellipsoid
};

namespace wgs84 {
inline constexpr double semi_major = 6378137.0;
inline constexpr double flattening = 1.0 / 298.257223563;
inline constexpr double semi_minor = semi_major * (1.0 - flattening);
inline constexpr double e2 = flattening * (2.0 - flattening);  // first eccentricity squared
}  // namespace wgs84

Eigen::Vector3d geodetic_to_ecef(const Geodetic& g);
Geodetic ecef_to_geodetic(const Eigen::Vector3d& p);

// Columns: east, north, up unit vectors at (lon, lat), in ECEF.
Eigen::Matrix3d enu_basis(double lon_deg, double lat_deg);

// The outward ellipsoid normal at a geodetic point (= the up vector).
Eigen::Vector3d ellipsoid_normal(double lon_deg, double lat_deg);

}  // namespace tessera::geometry::synth
