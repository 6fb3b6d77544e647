// The grid of a DSM: a north-up raster of square or rectangular cells on a
// WGS84 UTM zone, as every DSM of the pipeline has (pairwise, fused, LiDAR,
// the synthetic truth).
//
// Conventions: cell (i, j) = (column, row), row 0 the northernmost; (e0, n0)
// is the CENTRE of cell (0, 0), so cell (i, j) is centred at
// (e0 + i dx, n0 + j dy) with dx > 0 and dy < 0. GDAL's geotransform
// describes corners: its origin is (e0 - dx / 2, n0 - dy / 2), which
// geotransform() and read_dsm_grid() convert.
// Failure modes: read_dsm_grid() throws InputError naming the file for a
// missing or unreadable raster, no or a rotated geotransform, cells that are
// not north-up, no CRS, or a CRS that is not WGS84 / UTM (a UTM CRS whose
// datum has no EPSG code is taken as WGS84); covering() throws InputError for
// a non-positive cell or an empty box.
#pragma once

#include <Eigen/Core>

#include <array>
#include <cmath>
#include <filesystem>

#include "tessera/core/chip_file.hpp"
#include "tessera/core/rect.hpp"
#include "tessera/geometry/crs.hpp"

namespace tessera::geometry {

struct DsmGrid {
  UtmZone zone;
  double e0 = 0, n0 = 0;   // easting, northing of the centre of cell (0, 0)
  double dx = 1, dy = -1;  // cell size (m); dy < 0: rows go south
  i64 width = 0, height = 0;

  Rect extent() const { return Rect{0, 0, width, height}; }
  double easting(double i) const { return e0 + i * dx; }
  double northing(double j) const { return n0 + j * dy; }
  // Continuous cell coordinates of (easting, northing): cell (i, j) spans
  // [i - 0.5, i + 0.5) x [j - 0.5, j + 0.5).
  Eigen::Vector2d cell_of(double easting, double northing) const {
    return {(easting - e0) / dx, (northing - n0) / dy};
  }
  // GDAL's geotransform (corner origin).
  std::array<double, 6> geotransform() const { return {e0 - 0.5 * dx, dx, 0.0, n0 - 0.5 * dy, 0.0, dy}; }
  // The chip metadata of a raster on this grid: "geotransform" and "srs_wkt"
  // (raster::kGeoTransformKey, kSrsWktKey), for GeoTIFF exports.
  Metadata metadata() const;
  // Same zone, size and cell centres (to 1 mm).
  bool same_as(const DsmGrid& other) const;

  // The smallest grid of cells `cell` x `cell`, with cell edges on multiples
  // of `cell` (so grids of one AOI share their cells), that covers the box
  // [e_min, e_max] x [n_min, n_max].
  static DsmGrid covering(const UtmZone& zone, double e_min, double e_max, double n_min, double n_max, double cell);
};

// The grid of band 1 of a raster (any format tessera::raster reads).
DsmGrid read_dsm_grid(const std::filesystem::path& path);

}  // namespace tessera::geometry
