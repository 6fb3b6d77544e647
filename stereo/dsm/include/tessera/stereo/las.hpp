// LiDAR point clouds in the ASPRS LAS format, 1.2 to 1.4, rasterized into a
// DSM: per cell of a UTM grid, the highest point of the cell.
//
// Read: the public header (version, point data format 0-3 or 6-8, record
// length, point count, scale and offset), and the CRS from the variable
// length records of user "LASF_Projection": OGC WKT (record 2112; also from
// the extended records of LAS 1.4) or the GeoTIFF keys (record 34735, its
// ProjectedCSTypeGeoKey 3072 EPSG code). Points: X, Y, Z (scaled integers),
// return number, classification and the withheld flag; the rest of a record
// (and any extra bytes) is skipped.
//
// Rasterized (rasterize_las): the engine streams the grid in bands of full
// rows; each band reads the file's points in chunks of 65536 and keeps, per
// cell, the highest Z of the points in it that are not withheld and whose
// class is not excluded (by default 7 and 18, low and high noise). Points on
// another WGS84 UTM zone than the grid's are taken through lon/lat. Memory:
// a band and a chunk per tile in flight; the file is read once per band.
// Heights are the file's Z as they are (the pipeline expects metres above the
// WGS84 ellipsoid).
//
// Failure modes (InputError naming the file): not a LAS file (signature), a
// version before 1.2 or after 1.4, a point format outside 0-3 and 6-8, a
// record shorter than its format, a file shorter than its header says, no
// CRS or a CRS that is not WGS84 UTM; a compressed LAZ file gets an error
// saying that Debian ships no LAZ decoder and how to decompress it.
#pragma once

#include <nlohmann/json.hpp>

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "tessera/core/chip_file.hpp"
#include "tessera/core/stream.hpp"
#include "tessera/geometry/dsm_grid.hpp"

namespace tessera::stereo {

struct LasHeader {
  int version_major = 1, version_minor = 2;
  int point_format = 0;
  int record_length = 0;
  std::uint64_t points = 0;
  std::uint64_t point_data_offset = 0;
  double scale[3] = {1, 1, 1}, offset[3] = {0, 0, 0};
  double min[3] = {0, 0, 0}, max[3] = {0, 0, 0};
  std::string crs;                 // WKT, or "EPSG:<code>" from the GeoTIFF keys; empty when none
  geometry::UtmZone zone;          // of crs
};

LasHeader read_las_header(const std::filesystem::path& path);

struct LasRasterOptions {
  std::vector<int> exclude_classes{7, 18};
  bool skip_withheld = true;
  StreamOptions stream;            // tile_height: rows per band (the band is the grid's full width)
  void validate() const;
};

struct LasRasterSummary {
  std::uint64_t points = 0, used = 0, excluded_class = 0, withheld = 0, outside = 0;
  i64 cells = 0, valid_cells = 0;
  StreamSummary stream;
  double seconds = 0;
  nlohmann::json to_json() const;
};

// The highest point per cell of `grid`, into `out` (float32, the grid's
// size, NaN where no point fell). The caller commits the chip.
LasRasterSummary rasterize_las(const std::filesystem::path& path, const geometry::DsmGrid& grid, ChipFile& out,
                               const LasRasterOptions& options);

// rasterize_las() with files: OUT.tif (float32 GeoTIFF on the grid, NaN
// nodata) and OUT.json (the summary), published atomically.
LasRasterSummary write_las_dsm(const std::filesystem::path& path, const geometry::DsmGrid& grid,
                               const std::filesystem::path& out, const LasRasterOptions& options);

// The grid of cells `cell` on the point cloud's own zone that covers its
// header's bounding box (cell edges on multiples of the cell).
geometry::DsmGrid las_grid(const LasHeader& header, double cell);

// Whether a path names a LAS or LAZ file (by its extension).
bool is_point_cloud(const std::filesystem::path& path);

}  // namespace tessera::stereo
