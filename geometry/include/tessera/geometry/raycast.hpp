// Ray casting onto a DSM: for an image point and its RPC, the highest point
// where the viewing ray meets the surface (DESIGN.md section 5 step 10, the
// ground truth from LiDAR).
//
// The DSM is a north-up grid of heights on a UTM zone (read_dsm() takes a
// GeoTIFF through GDAL). Heights between cell centres are bilinear; a cell
// without data (NaN) makes the four cells around it unusable, so LiDAR gaps
// (walls, water, occlusions) should first be bridged with fill_gaps(), which
// interpolates linearly across each gap along its row and its column and
// averages the two: "bilinear interpolation across gaps".
//
// raycast(): the ray of (x, y) is the curve h -> localize(x, y, h). It is
// sampled exactly every knot_spacing_m of height (interpolated in between,
// for bounds only), and searched from above the DSM's highest cell down to
// below its lowest, in segments moving at most 8 cells horizontally. A
// segment is skipped when its lowest height is above every valid cell its
// bilinear patches can reach (a conservative bound: a bilinear patch never
// exceeds its corners); otherwise it is halved, upper half first, down to
// tolerance_m (default 5 mm, so the hit is within 1 cm), where the exact ray
// decides. The first crossing found is therefore the highest one; clips of
// the surface shallower than tolerance_m may be passed over.
//
// Status, never a silent wrong answer:
//   Hit                 the highest crossing (lon, lat, h, easting, northing);
//   Gap                 the ray passed through cells without data lower than a
//                       valid cell beside them (an unfilled gap, or entering the
//                       DSM from outside below its edge) before any hit;
//   Miss                the ray left the DSM or passed below it without a crossing;
//   LocalizationFailed  the RPC could not be inverted on the ray.
//
// Conventions: cell (i, j) = (column, row); the DSM's (e0, n0) is the CENTRE
// of cell (0, 0) (GDAL's geotransform origin is its top-left corner: read_dsm
// converts). Heights in metres above the WGS84 ellipsoid.
// Failure modes: read_dsm throws InputError for a missing file, a rotated
// geotransform, or a CRS that is not WGS84 / UTM; raycast throws InputError if
// the projection's zone differs from the DSM's or options are invalid.
#pragma once

#include <filesystem>
#include <utility>

#include "tessera/core/image.hpp"
#include "tessera/geometry/crs.hpp"
#include "tessera/geometry/rpc.hpp"

namespace tessera::geometry {

struct Dsm {
  Image<float> heights;   // width x height cells, row 0 = north; NaN = no data
  double e0 = 0, n0 = 0;  // easting, northing of the centre of cell (0, 0)
  double dx = 1, dy = -1; // cell size in metres (dy < 0: rows go south)
  UtmZone zone;

  // Bilinear height at (easting, northing); NaN outside the cell centres'
  // hull or when one of the four cells has no data.
  double sample(double easting, double northing) const;
  // Lowest and highest valid height; InputError if there is none.
  std::pair<double, double> height_range() const;
};

// Reads band 1 of a GeoTIFF (or any GDAL raster) on a WGS84 UTM grid; the
// band's nodata value becomes NaN.
Dsm read_dsm(const std::filesystem::path& path);

struct GapFillOptions {
  int max_gap_cells = 64;  // longest run of missing cells bridged along a row/column (>= 1)
  void validate() const;
};
// Fills missing cells in place; returns how many were filled.
i64 fill_gaps(Dsm& dsm, const GapFillOptions& options = {});

struct RaycastOptions {
  double tolerance_m = 0.005;      // final height bracket (m)
  double margin_m = 5.0;           // start this far above the highest cell, stop as far below the lowest
  double max_segment_m = 16.0;     // height span of the coarse search segments (m)
  double knot_spacing_m = 25.0;    // exact ray samples every this much height
  LocalizeOptions localize;
  void validate() const;
};

enum class RaycastStatus { Hit, Gap, Miss, LocalizationFailed };
const char* to_string(RaycastStatus s);

struct RayHit {
  RaycastStatus status = RaycastStatus::Miss;
  double lon = 0, lat = 0, h = 0;
  double easting = 0, northing = 0;
  int steps = 0;  // search segments visited (a cost measure)
  bool ok() const { return status == RaycastStatus::Hit; }
};

RayHit raycast(const RpcModel& rpc, const Dsm& dsm, const UtmProjection& utm, double x, double y,
               const RaycastOptions& options = {});

}  // namespace tessera::geometry
