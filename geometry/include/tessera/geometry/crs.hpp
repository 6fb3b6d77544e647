// WGS84 <-> UTM, analytic: the one UTM of the tree (DSM grids, ray casting,
// the synthetic scene and its cameras all use it). No GDAL: CRSs in general
// (DEMs in other projections, WKT) go through tessera::raster's CrsTransform.
//
// Zones: utm_zone_for() picks the zone of a point by the standard rule,
// zone = floor((lon + 180) / 6) + 1 (longitude taken to [-180, 180)), with
// the two standard exceptions of the UTM grid:
//  * Norway, band V (56 <= lat < 64): zone 32 is widened to 3 <= lon < 12,
//    so 31V covers only 0 <= lon < 3;
//  * Svalbard, band X (72 <= lat <= 84): zones 32X, 34X and 36X are unused;
//    31X covers 0 <= lon < 9, 33X 9..21, 35X 21..33, 37X 33..42.
// Boundaries belong to the zone (or band) on their east (north) side, e.g.
// (3.0, 56.0) is in 32V and (3.0, 64.0) in 31W; latitude 84 itself is in X.
// The hemisphere is north for lat >= 0. A whole AOI uses the zone of its
// centre. UTM is defined on -80 <= lat <= 84; outside, utm_zone_for() fails.
//
// Projection: transverse Mercator on the WGS84 ellipsoid, scale 0.9996 on
// the zone's central meridian (-183 + 6 * zone degrees, also for the widened
// zones), false easting 500 km, false northing 0 (north) or 10000 km
// (south): EPSG:326zz / 327zz. to_grid() is Krueger's series to fourth order
// in the third flattening (Karney 2011), whose truncation error is far below
// a micrometre; to_geodetic() inverts it by Newton iteration on the forward
// series, consistent with to_grid() to better than 1e-8 m. Against PROJ
// (raster::CrsTransform), out to 6 degrees from the central meridian (the
// widest zone exceptions) and up to 84 N, both directions agree to 2e-7 m
// (crs_test.cpp, which also checks the zone rule at every exception boundary).
//
// Conventions: longitude, latitude in degrees (longitude first, east and
// north positive); easting, northing in metres. Heights are not involved.
// Failure modes (InputError): utm_zone_for() with a non-finite point or a
// latitude outside [-80, 84]; a zone number outside 1..60; to_grid() of a
// latitude outside [-90, 90] (NaN included) and to_geodetic() of a
// non-finite point, naming the point (its index in the batch calls).
// Thread safety: UtmProjection is a small immutable value; copy it freely
// and use it from any thread.
#pragma once

#include <Eigen/Core>
#include <Eigen/LU>

#include <span>
#include <string>

namespace tessera::geometry {

struct UtmZone {
  int number = 0;  // 1..60
  bool north = true;
  int epsg() const { return (north ? 32600 : 32700) + number; }
  // "31N", "40S".
  std::string name() const { return std::to_string(number) + (north ? "N" : "S"); }
  double central_meridian_deg() const { return -183.0 + 6.0 * number; }
  bool operator==(const UtmZone&) const = default;
};

// The zone of (lon, lat) by the rule above (with the Norway and Svalbard
// exceptions).
UtmZone utm_zone_for(double lon, double lat);
// The zone of an EPSG code 326zz / 327zz, or InputError.
UtmZone utm_zone_from_epsg(int epsg);

// A quadratic model of UtmProjection::to_grid() around one point, for the
// many points of a small region (the ground points of one triangulation
// block): a few multiplications instead of the series' transcendental
// functions. It agrees with to_grid() to 2e-6 m within 300 m of its point
// and 1e-4 m within 1 km (crs_test.cpp: 1.2e-6 and 4.1e-5 m measured); the
// error grows with the cube of the distance.
struct LocalUtmModel {
  double lon0 = 0, lat0 = 0;         // degrees
  Eigen::Vector2d grid0;             // to_grid(lon0, lat0)
  Eigen::Matrix2d jacobian;          // d(E, N) / d(lon, lat), m per degree
  Eigen::Matrix2d hessian_e, hessian_n;  // second derivatives of E and N, m per degree^2
  Eigen::Vector2d to_grid(double lon, double lat) const {
    const Eigen::Vector2d d(lon - lon0, lat - lat0);
    return grid0 + jacobian * d + 0.5 * Eigen::Vector2d(d.dot(hessian_e * d), d.dot(hessian_n * d));
  }
  // The model's inverse, (E, N) -> (lon, lat): the linear step, then
  // fixed-point corrections with the constant Jacobian (the quadratic part
  // is about 1e-5 of the linear one within a kilometre, so four steps leave
  // far less than the model's own error).
  Eigen::Vector2d to_geodetic(double easting, double northing) const {
    const Eigen::Matrix2d inverse = jacobian.inverse();
    const Eigen::Vector2d target(easting, northing);
    Eigen::Vector2d ll = Eigen::Vector2d(lon0, lat0) + inverse * (target - grid0);
    for (int i = 0; i < 4; ++i) ll += inverse * (target - to_grid(ll.x(), ll.y()));
    return ll;
  }
};

class UtmProjection {
 public:
  explicit UtmProjection(UtmZone zone);
  const UtmZone& zone() const { return zone_; }

  // (lon, lat) degrees -> (easting, northing) metres.
  Eigen::Vector2d to_grid(double lon, double lat) const;
  // (easting, northing) metres -> (lon, lat) degrees.
  Eigen::Vector2d to_geodetic(double easting, double northing) const;
  // d(easting, northing) / d(lon, lat) in metres per degree.
  Eigen::Matrix2d jacobian(double lon, double lat) const;
  // The quadratic model of to_grid() around (lon, lat).
  LocalUtmModel local_model(double lon, double lat) const;

  // In place, many points: on entry x = lon, y = lat; on return x = easting,
  // y = northing. x and y must have the same size (InputError).
  void to_grid(std::span<double> x, std::span<double> y) const;
  // In place: on entry x = easting, y = northing; on return x = lon, y = lat.
  void to_geodetic(std::span<double> x, std::span<double> y) const;

 private:
  UtmZone zone_;
  double lon0_rad_;
  double k0A_;
  double alpha_[4];
  double n_;
};

}  // namespace tessera::geometry
