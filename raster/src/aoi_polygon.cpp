#include "tessera/raster/aoi_polygon.hpp"

#include <gdal.h>
#include <ogr_api.h>
#include <ogr_srs_api.h>

#include <memory>

#include "gdal_common.hpp"
#include "tessera/core/error.hpp"

namespace tessera::raster {

namespace {

struct DatasetCloser {
  void operator()(void* ds) const { GDALClose(ds); }
};
struct FeatureDestroyer {
  void operator()(void* f) const { OGR_F_Destroy(static_cast<OGRFeatureH>(f)); }
};

}  // namespace

std::vector<std::array<double, 2>> read_aoi_polygon(const std::filesystem::path& path) {
  detail::GdalErrorScope errors;
  GDALAllRegister();
  if (!std::filesystem::exists(path)) fail_input(path.string(), ": no such AOI file");
  const std::unique_ptr<void, DatasetCloser> ds(GDALOpenEx(path.c_str(), GDAL_OF_VECTOR | GDAL_OF_READONLY, nullptr, nullptr, nullptr));
  if (!ds) fail_input(path.string(), ": not a vector file OGR reads (KML, GeoJSON, ...)", detail::GdalErrorScope::last());
  if (GDALDatasetGetLayerCount(ds.get()) < 1) fail_input(path.string(), ": has no layer");
  OGRLayerH layer = GDALDatasetGetLayer(ds.get(), 0);
  OGR_L_ResetReading(layer);
  std::vector<std::array<double, 2>> ring;
  while (ring.empty()) {
    const std::unique_ptr<void, FeatureDestroyer> feature(OGR_L_GetNextFeature(layer));
    if (!feature) break;
    OGRGeometryH g = OGR_F_GetGeometryRef(static_cast<OGRFeatureH>(feature.get()));
    if (!g) continue;
    const OGRwkbGeometryType type = wkbFlatten(OGR_G_GetGeometryType(g));
    if (type == wkbMultiPolygon && OGR_G_GetGeometryCount(g) > 0) g = OGR_G_GetGeometryRef(g, 0);
    else if (type != wkbPolygon) continue;
    if (OGR_G_GetGeometryCount(g) < 1) continue;
    OGRGeometryH exterior = OGR_G_GetGeometryRef(g, 0);
    std::unique_ptr<void, void (*)(void*)> transform(nullptr, [](void* t) { OCTDestroyCoordinateTransformation(t); });
    OGRSpatialReferenceH srs = OGR_G_GetSpatialReference(g);
    if (!srs) srs = OGR_L_GetSpatialRef(layer);
    if (srs) {
      OGRSpatialReferenceH wgs84 = OSRNewSpatialReference(nullptr);
      OSRImportFromEPSG(wgs84, 4326);
      OSRSetAxisMappingStrategy(wgs84, OAMS_TRADITIONAL_GIS_ORDER);
      OGRSpatialReferenceH source = OSRClone(srs);
      OSRSetAxisMappingStrategy(source, OAMS_TRADITIONAL_GIS_ORDER);
      if (!OSRIsSame(source, wgs84)) {
        transform.reset(OCTNewCoordinateTransformation(source, wgs84));
        if (!transform) {
          OSRDestroySpatialReference(source), OSRDestroySpatialReference(wgs84);
          fail_input(path.string(), ": its CRS cannot be transformed to WGS84", detail::GdalErrorScope::last());
        }
      }
      OSRDestroySpatialReference(source), OSRDestroySpatialReference(wgs84);
    }
    const int n = OGR_G_GetPointCount(exterior);
    for (int i = 0; i < n; ++i) {
      double x = OGR_G_GetX(exterior, i), y = OGR_G_GetY(exterior, i), z = 0;
      if (transform && !OCTTransform(static_cast<OGRCoordinateTransformationH>(transform.get()), 1, &x, &y, &z))
        fail_input(path.string(), ": vertex ", i, " (", x, ", ", y, ") does not transform to WGS84");
      ring.push_back({x, y});
    }
  }
  if (ring.size() > 1 && ring.front() == ring.back()) ring.pop_back();
  if (ring.empty()) fail_input(path.string(), ": no polygon in its first layer (the AOI must be a polygon)");
  if (ring.size() < 3) fail_input(path.string(), ": the AOI polygon has ", ring.size(), " distinct vertices (at least 3)");
  for (const auto& p : ring)
    if (!(p[0] >= -180 && p[0] <= 360 && p[1] >= -90 && p[1] <= 90))
      fail_input(path.string(), ": vertex (", p[0], ", ", p[1], ") is not a longitude and latitude");
  return ring;
}

}  // namespace tessera::raster
