// An AOI polygon from a vector file (KML, GeoJSON, a shapefile, any format
// OGR reads), as lon/lat degrees on WGS84: the exterior ring of the first
// polygon (or first part of a multipolygon) of the first layer, without the
// closing vertex. Coordinates in another CRS are transformed to WGS84
// (longitude first, whatever the CRS's axis order).
//
// Failure modes: a file that is missing or not a vector dataset OGR opens, a
// dataset without layers, a layer without a polygon, a ring of fewer than
// three distinct vertices, a CRS OGR cannot transform to WGS84: InputError
// naming the file and what is wrong.
// Thread safety: every call opens its own dataset.
#pragma once

#include <array>
#include <filesystem>
#include <vector>

namespace tessera::raster {

std::vector<std::array<double, 2>> read_aoi_polygon(const std::filesystem::path& path);

}  // namespace tessera::raster
