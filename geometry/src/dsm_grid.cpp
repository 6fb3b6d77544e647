#include "tessera/geometry/dsm_grid.hpp"

#include <cmath>

#include "tessera/core/error.hpp"
#include "tessera/raster/crs.hpp"
#include "tessera/raster/gdal_io.hpp"

namespace tessera::geometry {

Metadata DsmGrid::metadata() const {
  return {{raster::kGeoTransformKey, raster::format_geotransform(geotransform())},
          {raster::kSrsWktKey, raster::utm_zone_wkt(zone.number, zone.north)}};
}

bool DsmGrid::same_as(const DsmGrid& o) const {
  return zone == o.zone && width == o.width && height == o.height && std::abs(e0 - o.e0) < 1e-3 &&
         std::abs(n0 - o.n0) < 1e-3 && std::abs(dx - o.dx) * static_cast<double>(width) < 1e-3 &&
         std::abs(dy - o.dy) * static_cast<double>(height) < 1e-3;
}

DsmGrid DsmGrid::covering(const UtmZone& zone, double e_min, double e_max, double n_min, double n_max, double cell) {
  if (!(cell > 0) || !std::isfinite(cell)) fail_input("DSM grid: the cell size ", cell, " m must be finite and > 0");
  if (!(e_min <= e_max && n_min <= n_max) || !std::isfinite(e_min + e_max + n_min + n_max))
    fail_input("DSM grid: the box [", e_min, ", ", e_max, "] x [", n_min, ", ", n_max, "] is empty or not finite");
  const double left = std::floor(e_min / cell) * cell, right = std::ceil(e_max / cell) * cell;
  const double bottom = std::floor(n_min / cell) * cell, top = std::ceil(n_max / cell) * cell;
  DsmGrid g;
  g.zone = zone;
  g.dx = cell;
  g.dy = -cell;
  g.width = std::max<i64>(1, std::llround((right - left) / cell));
  g.height = std::max<i64>(1, std::llround((top - bottom) / cell));
  g.e0 = left + 0.5 * cell;
  g.n0 = top - 0.5 * cell;
  return g;
}

DsmGrid read_dsm_grid(const std::filesystem::path& path) {
  const std::string name = path.string();
  if (!std::filesystem::exists(path)) fail_input(name, ": no such DSM file");
  const auto src = raster::GdalSource::open(path);
  const auto gt = src->geotransform();
  if (!gt) fail_input(name, ": the DSM has no geotransform");
  if ((*gt)[2] != 0 || (*gt)[4] != 0)
    fail_input(name, ": the DSM grid is rotated (geotransform terms 2 and 4 must be 0)");
  if (!((*gt)[1] > 0 && (*gt)[5] < 0))
    fail_input(name, ": the DSM grid is not north-up (the geotransform's cell sizes are ", (*gt)[1], ", ", (*gt)[5],
               "; expected > 0 and < 0)");
  if (src->srs_wkt().empty()) fail_input(name, ": the DSM has no CRS (a WGS84 UTM zone is required)");
  const raster::CrsInfo crs = raster::describe_crs(src->srs_wkt(), name);
  if (crs.utm_zone == 0) fail_input(name, ": the DSM's CRS '", crs.name, "' is not UTM (a WGS84 UTM zone is required)");
  if (crs.geographic_epsg != 0 && crs.geographic_epsg != 4326)
    fail_input(name, ": the DSM's UTM zone is not on WGS84 (datum EPSG:", crs.geographic_epsg, ")");
  DsmGrid g;
  g.zone = UtmZone{crs.utm_zone, crs.utm_north};
  g.dx = (*gt)[1];
  g.dy = (*gt)[5];
  g.e0 = (*gt)[0] + 0.5 * g.dx;
  g.n0 = (*gt)[3] + 0.5 * g.dy;
  const RasterInfo info = src->info();
  g.width = info.width;
  g.height = info.height;
  return g;
}

}  // namespace tessera::geometry
