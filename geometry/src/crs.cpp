#include "tessera/geometry/crs.hpp"

#include <ogr_spatialref.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "gdal_init.hpp"
#include "tessera/core/error.hpp"

namespace tessera::geometry {

UtmZone utm_zone_for(double lon, double lat) {
  if (!std::isfinite(lon) || !std::isfinite(lat)) fail_input("utm_zone_for: point (", lon, ", ", lat, ") is not finite");
  if (lat < -80.0 || lat > 84.0)
    fail_input("utm_zone_for: latitude ", lat, " is outside the UTM range [-80, 84] degrees");
  const double l = lon - 360.0 * std::floor((lon + 180.0) / 360.0);  // to [-180, 180)
  int zone = static_cast<int>(std::floor((l + 180.0) / 6.0)) + 1;
  zone = std::clamp(zone, 1, 60);
  // Exceptions: south-west Norway, and Svalbard.
  if (lat >= 56.0 && lat < 64.0 && l >= 3.0 && l < 12.0) zone = 32;
  if (lat >= 72.0) {
    if (l >= 0.0 && l < 9.0) zone = 31;
    else if (l >= 9.0 && l < 21.0) zone = 33;
    else if (l >= 21.0 && l < 33.0) zone = 35;
    else if (l >= 33.0 && l < 42.0) zone = 37;
  }
  return UtmZone{zone, lat >= 0.0};
}

UtmZone utm_zone_from_epsg(int epsg) {
  if (epsg > 32600 && epsg <= 32660) return UtmZone{epsg - 32600, true};
  if (epsg > 32700 && epsg <= 32760) return UtmZone{epsg - 32700, false};
  fail_input("EPSG:", epsg, " is not a WGS84 UTM zone (32601..32660 or 32701..32760)");
}

struct UtmProjection::Impl {
  OGRSpatialReference wgs84, utm;
  OGRCoordinateTransformation* forward = nullptr;
  OGRCoordinateTransformation* inverse = nullptr;
  ~Impl() {
    OGRCoordinateTransformation::DestroyCT(forward);
    OGRCoordinateTransformation::DestroyCT(inverse);
  }
};

UtmProjection::UtmProjection(UtmZone zone) : zone_(zone), impl_(std::make_unique<Impl>()) {
  if (zone.zone < 1 || zone.zone > 60) fail_input("UtmProjection: zone ", zone.zone, " is not in 1..60");
  ensure_gdal_registered();
  impl_->wgs84.importFromEPSG(4326);
  impl_->wgs84.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  if (impl_->utm.importFromEPSG(zone.epsg()) != OGRERR_NONE)
    fail_input("UtmProjection: PROJ does not know EPSG:", zone.epsg());
  impl_->utm.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  impl_->forward = OGRCreateCoordinateTransformation(&impl_->wgs84, &impl_->utm);
  impl_->inverse = OGRCreateCoordinateTransformation(&impl_->utm, &impl_->wgs84);
  if (!impl_->forward || !impl_->inverse)
    fail_input("UtmProjection: PROJ cannot transform between EPSG:4326 and EPSG:", zone.epsg());
}

UtmProjection::~UtmProjection() = default;
UtmProjection::UtmProjection(UtmProjection&&) noexcept = default;
UtmProjection& UtmProjection::operator=(UtmProjection&&) noexcept = default;

namespace {
void transform(OGRCoordinateTransformation* ct, std::span<double> x, std::span<double> y, const char* what,
               const UtmZone& zone) {
  if (x.size() != y.size()) fail_input(what, ": x and y must have the same size (", x.size(), " vs ", y.size(), ")");
  if (x.empty()) return;
  std::vector<int> ok(x.size());
  const bool all = ct->Transform(x.size(), x.data(), y.data(), nullptr, ok.data());
  for (std::size_t i = 0; i < x.size(); ++i)
    if (!ok[i] || !std::isfinite(x[i]) || !std::isfinite(y[i]))
      fail_input(what, " (UTM ", zone.name(), "): PROJ failed on point ", i, " of ", x.size(),
                 " (outside the projection's domain?)");
  if (!all) fail_input(what, " (UTM ", zone.name(), "): PROJ transformation failed");
}
}  // namespace

void UtmProjection::to_utm(std::span<double> x, std::span<double> y) const {
  transform(impl_->forward, x, y, "to_utm", zone_);
}
void UtmProjection::to_wgs84(std::span<double> x, std::span<double> y) const {
  transform(impl_->inverse, x, y, "to_wgs84", zone_);
}
void UtmProjection::to_utm(double lon, double lat, double& easting, double& northing) const {
  easting = lon, northing = lat;
  to_utm(std::span<double>(&easting, 1), std::span<double>(&northing, 1));
}
void UtmProjection::to_wgs84(double easting, double northing, double& lon, double& lat) const {
  lon = easting, lat = northing;
  to_wgs84(std::span<double>(&lon, 1), std::span<double>(&lat, 1));
}

}  // namespace tessera::geometry
