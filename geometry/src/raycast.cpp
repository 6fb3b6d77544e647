#include "tessera/geometry/raycast.hpp"

#include <gdal.h>
#include <ogr_srs_api.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <vector>

#include "gdal_init.hpp"
#include "tessera/core/error.hpp"

namespace tessera::geometry {

namespace {
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
}

double Dsm::sample(double easting, double northing) const {
  const double fx = (easting - e0) / dx, fy = (northing - n0) / dy;
  const i64 w = heights.width(), h = heights.height();
  if (!(fx >= 0 && fy >= 0 && fx <= static_cast<double>(w - 1) && fy <= static_cast<double>(h - 1))) return kNaN;
  i64 i = static_cast<i64>(fx), j = static_cast<i64>(fy);
  if (i == w - 1) --i;  // the last column/row: interpolate in the cell before
  if (j == h - 1) --j;
  if (i < 0 || j < 0) {
    // A one-cell-wide DSM: only exact centres are defined.
    if (w == 1 && h == 1) return heights(0, 0);
    return kNaN;
  }
  const double u = fx - static_cast<double>(i), v = fy - static_cast<double>(j);
  const double a = heights(i, j), b = heights(i + 1, j), c = heights(i, j + 1), d = heights(i + 1, j + 1);
  return (1 - v) * ((1 - u) * a + u * b) + v * ((1 - u) * c + u * d);
}

std::pair<double, double> Dsm::height_range() const {
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (i64 j = 0; j < heights.height(); ++j)
    for (i64 i = 0; i < heights.width(); ++i) {
      const float v = heights(i, j);
      if (std::isfinite(v)) lo = std::min(lo, double(v)), hi = std::max(hi, double(v));
    }
  if (!(lo <= hi)) fail_input("DSM has no valid height (all cells are no-data)");
  return {lo, hi};
}

Dsm read_dsm(const std::filesystem::path& path) {
  ensure_gdal_registered();
  const std::string name = path.string();
  if (!std::filesystem::exists(path)) fail_input(name, ": no such DSM file");
  GDALDatasetH ds = GDALOpen(path.c_str(), GA_ReadOnly);
  if (!ds) fail_input(name, ": GDAL cannot open the DSM");
  struct Close {
    GDALDatasetH d;
    ~Close() { GDALClose(d); }
  } close{ds};
  double gt[6];
  if (GDALGetGeoTransform(ds, gt) != CE_None) fail_input(name, ": the DSM has no geotransform");
  if (gt[2] != 0 || gt[4] != 0) fail_input(name, ": the DSM grid is rotated (geotransform terms 2 and 4 must be 0)");
  OGRSpatialReferenceH srs = GDALGetSpatialRef(ds);
  if (!srs) fail_input(name, ": the DSM has no CRS (a WGS84 UTM zone is required)");
  int north = 0;
  const int zone = OSRGetUTMZone(srs, &north);
  const char* auth = OSRGetAuthorityName(srs, nullptr);
  const char* geo_auth = OSRGetAuthorityCode(srs, "GEOGCS");
  if (zone == 0) fail_input(name, ": the DSM's CRS is not UTM (a WGS84 UTM zone is required)");
  if (geo_auth && std::string(geo_auth) != "4326")
    fail_input(name, ": the DSM's UTM zone is not on WGS84 (datum EPSG:", geo_auth, ")");
  (void)auth;
  const int w = GDALGetRasterXSize(ds), h = GDALGetRasterYSize(ds);
  Dsm dsm;
  dsm.zone = UtmZone{zone, north != 0};
  dsm.dx = gt[1], dsm.dy = gt[5];
  dsm.e0 = gt[0] + 0.5 * gt[1];
  dsm.n0 = gt[3] + 0.5 * gt[5];
  dsm.heights = Image<float>(w, h);
  GDALRasterBandH band = GDALGetRasterBand(ds, 1);
  if (GDALRasterIO(band, GF_Read, 0, 0, w, h, dsm.heights.data(), w, h, GDT_Float32, 0, 0) != CE_None)
    fail_input(name, ": reading the DSM's band 1 failed");
  int has_nodata = 0;
  const double nodata = GDALGetRasterNoDataValue(band, &has_nodata);
  if (has_nodata) {
    const float nd = static_cast<float>(nodata);
    for (i64 j = 0; j < h; ++j)
      for (i64 i = 0; i < w; ++i)
        if (dsm.heights(i, j) == nd) dsm.heights(i, j) = std::numeric_limits<float>::quiet_NaN();
  }
  return dsm;
}

void GapFillOptions::validate() const {
  if (max_gap_cells < 1) fail_input("GapFillOptions.max_gap_cells = ", max_gap_cells, ": must be >= 1");
}

i64 fill_gaps(Dsm& dsm, const GapFillOptions& options) {
  options.validate();
  const i64 w = dsm.heights.width(), h = dsm.heights.height();
  // Sum and count of the row and column interpolations per cell.
  std::vector<double> sum(static_cast<std::size_t>(w * h), 0.0);
  std::vector<int> count(static_cast<std::size_t>(w * h), 0);
  auto bridge = [&](i64 n, auto&& value, auto&& index) {
    i64 k = 0;
    while (k < n) {
      if (std::isfinite(value(k))) {
        ++k;
        continue;
      }
      i64 end = k;
      while (end < n && !std::isfinite(value(end))) ++end;
      // Missing run [k, end): bridge it when both sides are valid and it is short.
      if (k > 0 && end < n && end - k <= options.max_gap_cells) {
        const double a = value(k - 1), b = value(end);
        for (i64 m = k; m < end; ++m) {
          const double t = static_cast<double>(m - (k - 1)) / static_cast<double>(end - (k - 1));
          sum[static_cast<std::size_t>(index(m))] += a + t * (b - a);
          ++count[static_cast<std::size_t>(index(m))];
        }
      }
      k = end;
    }
  };
  for (i64 j = 0; j < h; ++j)
    bridge(w, [&](i64 i) { return double(dsm.heights(i, j)); }, [&](i64 i) { return j * w + i; });
  for (i64 i = 0; i < w; ++i)
    bridge(h, [&](i64 j) { return double(dsm.heights(i, j)); }, [&](i64 j) { return j * w + i; });
  i64 filled = 0;
  for (i64 j = 0; j < h; ++j)
    for (i64 i = 0; i < w; ++i) {
      const std::size_t k = static_cast<std::size_t>(j * w + i);
      if (count[k] > 0) {
        dsm.heights(i, j) = static_cast<float>(sum[k] / count[k]);
        ++filled;
      }
    }
  return filled;
}

void RaycastOptions::validate() const {
  if (!(tolerance_m > 0 && std::isfinite(tolerance_m))) fail_input("RaycastOptions.tolerance_m = ", tolerance_m, ": must be finite and > 0");
  if (!(margin_m >= 0 && std::isfinite(margin_m))) fail_input("RaycastOptions.margin_m = ", margin_m, ": must be finite and >= 0");
  if (!(max_segment_m > 0)) fail_input("RaycastOptions.max_segment_m = ", max_segment_m, ": must be > 0");
  if (!(knot_spacing_m > 0)) fail_input("RaycastOptions.knot_spacing_m = ", knot_spacing_m, ": must be > 0");
  localize.validate();
}

const char* to_string(RaycastStatus s) {
  switch (s) {
    case RaycastStatus::Hit: return "hit";
    case RaycastStatus::Gap: return "gap";
    case RaycastStatus::Miss: return "miss";
    case RaycastStatus::LocalizationFailed: return "localization failed";
  }
  return "unknown";
}

RayHit raycast(const RpcModel& rpc, const Dsm& dsm, const UtmProjection& utm, double x, double y,
               const RaycastOptions& o) {
  o.validate();
  if (!(utm.zone() == dsm.zone))
    fail_input("raycast: the projection is UTM ", utm.zone().name(), " but the DSM is on UTM ", dsm.zone.name());
  RayHit out;
  const auto [h_min, h_max] = dsm.height_range();
  const double top = h_max + o.margin_m, bottom = h_min - o.margin_m;
  bool localization_failed = false;
  // Exact point of the ray at height h (easting, northing, lon, lat).
  auto exact = [&](double h, double& e, double& n, double& lon, double& lat) {
    const Localization l = localize(rpc, x, y, h, o.localize);
    if (!l.ok()) {
      localization_failed = true;
      return false;
    }
    lon = l.lon, lat = l.lat;
    utm.to_utm(l.lon, l.lat, e, n);
    return true;
  };
  // Knots of the ray, top to bottom; in between the ray is interpolated
  // linearly (for bounds only: every decision near the surface is exact).
  const int segments = std::max(1, static_cast<int>(std::ceil((top - bottom) / o.knot_spacing_m)));
  std::vector<double> ke(static_cast<std::size_t>(segments + 1)), kn(ke.size());
  double rate = 0;  // horizontal metres per metre of height
  for (int k = 0; k <= segments; ++k) {
    double lon, lat;
    if (!exact(top - (top - bottom) * k / segments, ke[k], kn[k], lon, lat)) {
      out.status = RaycastStatus::LocalizationFailed;
      return out;
    }
    if (k > 0) rate = std::max(rate, std::hypot(ke[k] - ke[k - 1], kn[k] - kn[k - 1]) / ((top - bottom) / segments));
  }
  auto interpolated = [&](double h, double& e, double& n) {
    const double t = (top - h) / (top - bottom) * segments;
    const int k = std::clamp(static_cast<int>(t), 0, segments - 1);
    const double u = t - k;
    e = ke[k] + u * (ke[k + 1] - ke[k]);
    n = kn[k] + u * (kn[k + 1] - kn[k]);
  };
  // Highest valid cell value in the cells whose bilinear patches the segment
  // [hi, lo] of the ray can touch: the bilinear surface there is below it.
  const i64 w = dsm.heights.width(), hgt = dsm.heights.height();
  auto upper_bound = [&](double hi, double lo) {
    double e1, n1, e2, n2;
    interpolated(hi, e1, n1);
    interpolated(lo, e2, n2);
    const double slack = 1e-3;  // metres: the interpolated ray is within microns of the exact one
    const double fx1 = (std::min(e1, e2) - slack - dsm.e0) / dsm.dx, fx2 = (std::max(e1, e2) + slack - dsm.e0) / dsm.dx;
    const double fy1 = (std::min(n1, n2) - slack - dsm.n0) / dsm.dy, fy2 = (std::max(n1, n2) + slack - dsm.n0) / dsm.dy;
    const i64 i0 = std::max<i64>(0, static_cast<i64>(std::floor(std::min(fx1, fx2))));
    const i64 i1 = std::min<i64>(w - 1, static_cast<i64>(std::ceil(std::max(fx1, fx2))));
    const i64 j0 = std::max<i64>(0, static_cast<i64>(std::floor(std::min(fy1, fy2))));
    const i64 j1 = std::min<i64>(hgt - 1, static_cast<i64>(std::ceil(std::max(fy1, fy2))));
    double m = -std::numeric_limits<double>::infinity();
    for (i64 j = j0; j <= j1; ++j)
      for (i64 i = i0; i <= i1; ++i) {
        const float v = dsm.heights(i, j);
        if (std::isfinite(v)) m = std::max(m, double(v));
      }
    return m;
  };
  // h - DSM on the exact ray (NaN where the DSM has no data).
  auto clearance = [&](double h, double& e, double& n, double& lon, double& lat) {
    if (!exact(h, e, n, lon, lat)) return std::numeric_limits<double>::quiet_NaN();
    return h - dsm.sample(e, n);
  };
  // Depth-first search of the highest crossing in [lo, hi], upper half first.
  std::function<bool(double, double)> search = [&](double hi, double lo) -> bool {
    ++out.steps;
    if (localization_failed) return true;
    if (lo > upper_bound(hi, lo)) return false;  // the ray is above every cell it can touch
    if (hi - lo <= o.tolerance_m) {
      double e = 0, n = 0, lon = 0, lat = 0;
      const double f_lo = clearance(lo, e, n, lon, lat);
      if (localization_failed) return true;
      if (std::isnan(f_lo)) {
        // No data here, yet a valid cell next to it is higher than the ray:
        // the ray is inside a gap (or enters the DSM from outside, below its edge).
        out.status = RaycastStatus::Gap;
        out.h = lo, out.easting = e, out.northing = n, out.lon = lon, out.lat = lat;
        return true;
      }
      if (f_lo > 0) return false;
      double e2 = 0, n2 = 0, lon2 = 0, lat2 = 0;
      const double f_hi = clearance(hi, e2, n2, lon2, lat2);
      const double mid = 0.5 * (hi + lo);
      out.status = std::isfinite(f_hi) ? RaycastStatus::Hit : RaycastStatus::Gap;
      out.h = mid;
      exact(mid, out.easting, out.northing, out.lon, out.lat);  // a failure is reported by the caller
      return true;
    }
    const double mid = 0.5 * (hi + lo);
    return search(hi, mid) || search(mid, lo);
  };
  // Coarse segments moving at most 8 cells horizontally keep the bounds tight.
  const double cell = std::min(std::abs(dsm.dx), std::abs(dsm.dy));
  const double span = rate > 0 ? std::min(o.max_segment_m, 8 * cell / rate) : o.max_segment_m;
  const int pieces = std::max(1, static_cast<int>(std::ceil((top - bottom) / span)));
  for (int k = 0; k < pieces; ++k) {
    const double hi = top - (top - bottom) * k / pieces, lo = top - (top - bottom) * (k + 1) / pieces;
    if (search(hi, lo)) {
      if (localization_failed) out.status = RaycastStatus::LocalizationFailed;
      return out;
    }
  }
  out.status = localization_failed ? RaycastStatus::LocalizationFailed : RaycastStatus::Miss;
  return out;
}

}  // namespace tessera::geometry
