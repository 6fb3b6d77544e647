// Ray casting onto a DSM: for an image point and its RPC, the highest point
// where the viewing ray meets the surface (DESIGN.md section 5 step 10, the
// ground truth from LiDAR).
//
// The DSM is a north-up grid of heights on a UTM zone (dsm_grid.hpp; read_dsm() reads any
// raster tessera::raster opens, e.g. a GeoTIFF). Heights between cell centres are bilinear; a cell
// without data (NaN) makes the four cells around it unusable, so LiDAR gaps
// (walls, water, occlusions) should first be bridged with fill_gaps(), which
// interpolates linearly across each gap along its row and its column and
// averages the two: "bilinear interpolation across gaps".
//
// raycast(): the ray of (x, y) is the curve h -> localize(x, y, h). It is
// searched from above the DSM's highest cell down to below its lowest, in
// segments moving at most 8 cells horizontally. A segment is skipped when its
// lowest height is above every valid cell its bilinear patches can reach (a
// conservative bound: a bilinear patch never exceeds its corners); otherwise
// it is halved, upper half first, down to tolerance_m (default 5 mm, so the
// hit is within 1 cm), where the ray's clearance above the DSM decides. The
// first crossing found is therefore the highest one; clips of the surface
// shallower than tolerance_m may be passed over. Two methods trace the ray:
//
//  * RaycastMethod::Exact: the ray is sampled exactly every knot_spacing_m of
//    height (interpolated linearly in between, for the bounds only) and every
//    clearance is computed on the exact ray (one localization and one UTM
//    conversion each): robust but slow (tens of localizations per ray).
//  * RaycastMethod::Cached (default): the ray is localized once at four
//    Chebyshev heights of the search range and converted to UTM, and a cubic
//    in h through them (easting, northing) stands for the ray; a fifth exact
//    point (the middle height) checks it, and a ray whose cubic is off by
//    more than curve_tolerance_m there takes the Exact method instead. The
//    search runs on the cubic; at the final bracket the exact ray repeats the
//    decision, and if it disagrees (a crossing within the curve's error of a
//    surface edge) the ray is recast with the Exact method. Every reported
//    point (lon, lat, h, easting, northing) comes from the exact RPC.
//    Agreement with Exact: raycast_test.cpp (1 cm on a DSM with buildings).
//
// raycast_many(): the same for many image points at once: the Chebyshev and
// final localizations go through localize_many() and the UTM conversions
// through UtmProjection's batch call; batches run in parallel on TBB's
// threads, and the result of a point does not depend on the batch or the
// thread count.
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
// Failure modes: read_dsm throws InputError as read_dsm_grid (dsm_grid.hpp) does: for a missing or unreadable file,
// a missing, rotated or not north-up geotransform, or a CRS that is not WGS84 / UTM (a UTM
// CRS whose datum has no EPSG code is taken as WGS84); raycast throws InputError if
// the projection's zone differs from the DSM's or options are invalid.
#pragma once

#include <filesystem>
#include <span>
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

// Reads band 1 of a raster on a WGS84 UTM grid (raster::GdalSource: a
// GeoTIFF or anything GDAL reads), converted to float; the band's nodata
// value becomes NaN.
Dsm read_dsm(const std::filesystem::path& path);

struct GapFillOptions {
  int max_gap_cells = 64;  // longest run of missing cells bridged along a row/column (>= 1)
  void validate() const;
};
// Fills missing cells in place; returns how many were filled.
i64 fill_gaps(Dsm& dsm, const GapFillOptions& options = {});
// The same on a window of a DSM: out's cells (its rect inside the window's)
// are the window's, with the gaps bridged as fill_gaps() bridges them in the
// window alone (runs that reach the window's edge are not bridged). A window
// of out's rect grown by max_gap_cells + 1 (NaN beyond the raster) gives out
// exactly what the whole raster would: that is how a streamed fill is tiled.
i64 fill_gaps(View<const float> window, View<float> out, const GapFillOptions& options = {});

enum class RaycastMethod { Exact, Cached };
const char* to_string(RaycastMethod m);

struct RaycastOptions {
  RaycastMethod method = RaycastMethod::Cached;
  double tolerance_m = 0.005;      // final height bracket (m)
  double margin_m = 5.0;           // start this far above the highest cell, stop as far below the lowest
  double max_segment_m = 16.0;     // height span of the coarse search segments (m)
  double knot_spacing_m = 25.0;    // Exact: exact ray samples every this much height
  double curve_tolerance_m = 1e-4; // Cached: largest allowed cubic-vs-exact gap (m, horizontal)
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
  bool exact_fallback = false;  // Cached: the ray was recast with the Exact method
  bool ok() const { return status == RaycastStatus::Hit; }
};

// One ray. The DSM's height range is scanned on every call: for many rays use
// raycast_many().
RayHit raycast(const RpcModel& rpc, const Dsm& dsm, const UtmProjection& utm, double x, double y,
               const RaycastOptions& options = {});

struct RaycastSummary {
  i64 rays = 0, hits = 0, gaps = 0, misses = 0, localization_failed = 0;
  i64 exact_fallbacks = 0;  // Cached rays recast with the Exact method (curve check or final decision)
};

// Many rays: hits[i] for (x[i], y[i]); the spans must have the same size
// (InputError otherwise). Thread-safe (the inputs are read only); runs in
// parallel on TBB's threads, results independent of the thread count.
RaycastSummary raycast_many(const RpcModel& rpc, const Dsm& dsm, std::span<const double> x,
                            std::span<const double> y, std::span<RayHit> hits, const RaycastOptions& options = {});

}  // namespace tessera::geometry
