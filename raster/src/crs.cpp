#include "tessera/raster/crs.hpp"

#include <cpl_conv.h>
#include <ogr_spatialref.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <vector>

#include "gdal_common.hpp"
#include "tessera/core/error.hpp"

namespace tessera::raster {

using detail::GdalErrorScope;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Parses a CRS definition, or InputError naming source and the definition.
void parse_crs(OGRSpatialReference& srs, const std::string& crs, const std::string& source) {
  GdalErrorScope errors;
  if (crs.empty()) fail_input(source, ": no CRS given (WKT, EPSG:<code> or a PROJ string is required)");
  if (srs.SetFromUserInput(crs.c_str()) != OGRERR_NONE) {
    const std::string shown = crs.size() > 200 ? crs.substr(0, 200) + "..." : crs;
    fail_input(source, ": OGR cannot parse the CRS '", shown, "'", GdalErrorScope::last());
  }
  srs.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
}

std::string wkt_of(const OGRSpatialReference& srs, const std::string& source) {
  GdalErrorScope errors;
  char* wkt = nullptr;
  // WKT1 when the CRS has one (what GDAL writes into GeoTIFFs), else WKT2.
  if (srs.exportToWkt(&wkt) != OGRERR_NONE || !wkt || !*wkt) {
    CPLFree(wkt);
    wkt = nullptr;
    const char* const options[] = {"FORMAT=WKT2_2018", nullptr};
    if (srs.exportToWkt(&wkt, options) != OGRERR_NONE || !wkt)
      fail_input(source, ": OGR cannot export the CRS as WKT", GdalErrorScope::last());
  }
  std::string out = detail::one_line(wkt);
  CPLFree(wkt);
  return out;
}

int epsg_code(const OGRSpatialReference& srs, const char* node) {
  const char* name = srs.GetAuthorityName(node);
  const char* code = srs.GetAuthorityCode(node);
  if (!name || !code || std::strcmp(name, "EPSG") != 0) return 0;
  return std::atoi(code);
}

}  // namespace

struct CrsTransform::Impl {
  OGRSpatialReference wgs84, target;
  std::unique_ptr<OGRCoordinateTransformation> forward, inverse;
};

CrsTransform::CrsTransform(const std::string& crs, const std::string& source)
    : impl_(std::make_unique<Impl>()), source_(source) {
  parse_crs(impl_->target, crs, source);
  impl_->wgs84.importFromEPSG(4326);
  impl_->wgs84.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  wkt_ = wkt_of(impl_->target, source);
  GdalErrorScope errors;
  impl_->forward.reset(OGRCreateCoordinateTransformation(&impl_->wgs84, &impl_->target));
  impl_->inverse.reset(OGRCreateCoordinateTransformation(&impl_->target, &impl_->wgs84));
  if (!impl_->forward || !impl_->inverse)
    fail_input(source, ": PROJ has no transformation between WGS84 (EPSG:4326) and the CRS '",
               impl_->target.GetName() ? impl_->target.GetName() : "?", "'", GdalErrorScope::last());
}

CrsTransform::~CrsTransform() = default;
CrsTransform::CrsTransform(CrsTransform&&) noexcept = default;
CrsTransform& CrsTransform::operator=(CrsTransform&&) noexcept = default;

namespace {

std::size_t transform(OGRCoordinateTransformation& ct, std::span<double> x, std::span<double> y, const char* what,
                      const std::string& source) {
  if (x.size() != y.size())
    fail_input(source, ": CrsTransform::", what, ": x and y must have the same size (", x.size(), " vs ", y.size(),
               ")");
  if (x.empty()) return 0;
  std::vector<int> ok(x.size(), 0);
  {
    // A failed point is reported per point (ok[i] == 0), not as an error.
    GdalErrorScope errors;
    ct.Transform(x.size(), x.data(), y.data(), nullptr, ok.data());
  }
  std::size_t done = 0;
  for (std::size_t i = 0; i < x.size(); ++i) {
    if (ok[i] && std::isfinite(x[i]) && std::isfinite(y[i])) {
      ++done;
    } else {
      x[i] = kNaN;
      y[i] = kNaN;
    }
  }
  return done;
}

}  // namespace

std::size_t CrsTransform::from_wgs84(std::span<double> x, std::span<double> y) const {
  return transform(*impl_->forward, x, y, "from_wgs84", source_);
}
std::size_t CrsTransform::to_wgs84(std::span<double> x, std::span<double> y) const {
  return transform(*impl_->inverse, x, y, "to_wgs84", source_);
}
bool CrsTransform::from_wgs84(double& x, double& y) const {
  return from_wgs84(std::span<double>(&x, 1), std::span<double>(&y, 1)) == 1;
}
bool CrsTransform::to_wgs84(double& x, double& y) const {
  return to_wgs84(std::span<double>(&x, 1), std::span<double>(&y, 1)) == 1;
}

CrsInfo describe_crs(const std::string& crs, const std::string& source) {
  OGRSpatialReference srs;
  parse_crs(srs, crs, source);
  CrsInfo info;
  if (const char* name = srs.GetName()) info.name = name;
  info.geographic = srs.IsGeographic();
  info.projected = srs.IsProjected();
  info.epsg = epsg_code(srs, nullptr);
  info.geographic_epsg = epsg_code(srs, "GEOGCS");
  int north = 0;
  info.utm_zone = srs.GetUTMZone(&north);
  info.utm_north = north != 0;
  return info;
}

std::string utm_zone_wkt(int zone, bool north) {
  if (zone < 1 || zone > 60) fail_input("utm_zone_wkt: UTM zone ", zone, " is outside 1..60");
  const int epsg = (north ? 32600 : 32700) + zone;
  OGRSpatialReference srs;
  {
    GdalErrorScope errors;
    if (srs.importFromEPSG(epsg) != OGRERR_NONE)
      fail_input("utm_zone_wkt: PROJ's database does not know EPSG:", epsg, GdalErrorScope::last());
  }
  return wkt_of(srs, "EPSG:" + std::to_string(epsg));
}

}  // namespace tessera::raster
