// WGS84 geodesy for the synthetic AOI generator: geodetic <-> ECEF, the local
// east-north-up frame, and a UTM (transverse Mercator) projection.
//
// Conventions:
//  * Geodetic coordinates are longitude and latitude in degrees (east and
//    north positive) and height in metres above the WGS84 ellipsoid.
//  * ECEF is the Earth-centred, Earth-fixed frame in metres (x towards
//    (0 E, 0 N), z towards the north pole).
//  * ENU at a point: columns of enu_basis() are the unit east, north and up
//    vectors there, expressed in ECEF.
//  * UTM coordinates are easting/northing in metres (false easting 500 km,
//    false northing 10000 km in the southern hemisphere, scale 0.9996), the
//    same as EPSG:326zz / 327zz.
//
// Accuracy: ecef_to_geodetic inverts geodetic_to_ecef to better than 1e-9 m
// anywhere from the ground to orbit heights; the transverse Mercator forward
// series (Krueger, to fourth order in the third flattening) agrees with
// PROJ to better than 0.1 mm within the zone (measured 3.8e-5 m 3 deg off the
// central meridian), and to_geodetic() inverts to_grid()
// by Newton iteration on the forward series, so the pair is self-consistent
// to nanometres (synth_wgs84_test checks both against GDAL/PROJ).
//
// Failure modes: a latitude outside [-90, 90], or a UTM zone outside 1..60,
// is an InputError.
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

// A UTM zone: number 1..60 and hemisphere.
struct UtmZone {
  int number = 31;
  bool north = true;
  int epsg() const { return (north ? 32600 : 32700) + number; }
  double central_meridian_deg() const { return -183.0 + 6.0 * number; }
};
// The standard zone of a point (no Norway/Svalbard exceptions).
UtmZone utm_zone_of(double lon_deg, double lat_deg);

// Transverse Mercator in one UTM zone. Cheap to copy; thread-safe.
class UtmProjection {
 public:
  explicit UtmProjection(UtmZone zone);
  const UtmZone& zone() const { return zone_; }
  // (lon, lat) degrees -> (easting, northing) metres.
  Eigen::Vector2d to_grid(double lon_deg, double lat_deg) const;
  // (easting, northing) -> (lon, lat) degrees.
  Eigen::Vector2d to_geodetic(double easting, double northing) const;
  // Jacobian d(easting, northing) / d(lon_deg, lat_deg).
  Eigen::Matrix2d jacobian(double lon_deg, double lat_deg) const;

 private:
  UtmZone zone_;
  double lon0_rad_;
  double k0A_;
  double alpha_[4];
  double n_;
};

}  // namespace tessera::geometry::synth
