// CRS: WGS84 geographic <-> UTM through GDAL's OGR (PROJ underneath).
//
// utm_zone_for() picks the standard 6-degree zone of a point (with the
// Norway and Svalbard exceptions); a whole AOI uses the zone of its centre.
// UtmProjection converts arrays of points both ways in one PROJ call.
//
// Conventions: lon, lat in degrees (longitude first, whatever the EPSG axis
// order says: OAMS_TRADITIONAL_GIS_ORDER), easting/northing in metres of the
// zone's EPSG code (326zz north, 327zz south). Heights are not changed.
// Failure modes: a latitude outside [-80, 84] for UTM, a bad zone, or PROJ
// failing on a point throw InputError naming the point.
// Thread safety: a UtmProjection holds a PROJ transformation, which is not
// thread-safe: use one per thread (they are cheap to create).
#pragma once

#include <memory>
#include <span>
#include <string>

namespace tessera::geometry {

struct UtmZone {
  int zone = 0;       // 1..60
  bool north = true;
  int epsg() const { return (north ? 32600 : 32700) + zone; }
  std::string name() const { return std::to_string(zone) + (north ? "N" : "S"); }
  bool operator==(const UtmZone&) const = default;
};

// The UTM zone of (lon, lat). Throws InputError outside -80..84 degrees of
// latitude or for a non-finite point.
UtmZone utm_zone_for(double lon, double lat);
// The zone of an EPSG code 326zz / 327zz, or InputError.
UtmZone utm_zone_from_epsg(int epsg);

class UtmProjection {
 public:
  explicit UtmProjection(UtmZone zone);
  ~UtmProjection();
  UtmProjection(UtmProjection&&) noexcept;
  UtmProjection& operator=(UtmProjection&&) noexcept;
  UtmProjection(const UtmProjection&) = delete;
  UtmProjection& operator=(const UtmProjection&) = delete;

  const UtmZone& zone() const { return zone_; }

  // In place: on entry x = lon, y = lat; on return x = easting, y = northing.
  void to_utm(std::span<double> x, std::span<double> y) const;
  // In place: on entry x = easting, y = northing; on return x = lon, y = lat.
  void to_wgs84(std::span<double> x, std::span<double> y) const;

  void to_utm(double lon, double lat, double& easting, double& northing) const;
  void to_wgs84(double easting, double northing, double& lon, double& lat) const;

 private:
  struct Impl;
  UtmZone zone_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace tessera::geometry
