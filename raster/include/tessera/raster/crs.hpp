// Coordinate reference systems through GDAL's OGR (PROJ underneath): a
// transform between WGS84 geographic coordinates and any CRS, what a CRS is
// (UTM zone, datum), and the WKT of a WGS84 UTM zone. The other modules use
// these instead of OGR; geometry has its own analytic UTM for the hot paths
// (geometry/crs.hpp), which tests check against CrsTransform.
//
// Conventions:
//  * A CRS is given as anything OGR's SetFromUserInput takes: WKT (1 or 2),
//    "EPSG:<code>", a PROJ string. Raster files hand theirs on as one-line
//    WKT (GdalSource::srs_wkt(), chip metadata "srs_wkt").
//  * WGS84 is EPSG:4326. Coordinates are always in the traditional GIS
//    order, x first: (longitude, latitude) in degrees for geographic CRSs,
//    (easting, northing) for projected ones, whatever axis order the
//    authority defines (EPSG:4326 is officially latitude first; OGR's
//    OAMS_TRADITIONAL_GIS_ORDER is applied to both ends).
//  * Heights are not transformed (2D transforms).
//
// Failure modes: a CRS definition OGR cannot parse, or a pair of CRSs PROJ
// has no transformation between, throws tessera::InputError naming `source`
// (the file the definition came from, or what it is for) and the
// definition. Points PROJ cannot transform (outside the CRS's domain, NaN)
// are not errors: they come back as NaN and are left out of the count the
// transform returns, so a caller decides whether to skip or fail.
//
// Thread safety: a CrsTransform holds PROJ objects, which are not
// thread-safe: use one per thread (they take about a millisecond to make).
// The free functions may be called from any thread.
// Tested by tests/raster/crs_test.cpp.
#pragma once

#include <cstddef>
#include <memory>
#include <span>
#include <string>

namespace tessera::raster {

class CrsTransform {
 public:
  // WGS84 (EPSG:4326) <-> `crs`. `source` names where crs came from.
  CrsTransform(const std::string& crs, const std::string& source);
  ~CrsTransform();
  CrsTransform(CrsTransform&&) noexcept;
  CrsTransform& operator=(CrsTransform&&) noexcept;
  CrsTransform(const CrsTransform&) = delete;
  CrsTransform& operator=(const CrsTransform&) = delete;

  // In place: on entry x = longitude, y = latitude (degrees); on return x, y
  // in the CRS. Returns how many points were transformed; the others are NaN
  // in both coordinates. x and y must have the same size (InputError).
  std::size_t from_wgs84(std::span<double> x, std::span<double> y) const;
  // The other way: on entry x, y in the CRS; on return longitude, latitude.
  std::size_t to_wgs84(std::span<double> x, std::span<double> y) const;
  // One point; false (and x, y NaN) when it does not transform.
  bool from_wgs84(double& x, double& y) const;
  bool to_wgs84(double& x, double& y) const;

  // The target CRS as one-line WKT (OGR's WKT1 export).
  const std::string& wkt() const { return wkt_; }

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::string wkt_;
  std::string source_;
};

// What a CRS is, as far as the pipeline needs to know.
struct CrsInfo {
  std::string name;          // OGR's name, e.g. "WGS 84 / UTM zone 31N"
  bool geographic = false;   // longitude/latitude
  bool projected = false;    // easting/northing on a map projection
  int epsg = 0;              // the CRS's own EPSG code; 0 when it has none
  int geographic_epsg = 0;   // EPSG code of its geographic CRS (4326 = WGS84); 0 when unknown
  int utm_zone = 0;          // 1..60 when the projection is UTM, else 0
  bool utm_north = true;     // the UTM zone's hemisphere (meaningful when utm_zone != 0)
};
// Parses `crs` (see the conventions); InputError naming `source` when OGR
// cannot.
CrsInfo describe_crs(const std::string& crs, const std::string& source);

// One-line WKT of WGS 84 / UTM zone `zone` (1..60) in the given hemisphere:
// EPSG:326zz (north) or 327zz (south) as OGR exports it (WKT1). InputError
// for a zone outside 1..60.
std::string utm_zone_wkt(int zone, bool north);

}  // namespace tessera::raster
