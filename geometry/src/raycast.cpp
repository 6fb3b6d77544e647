#include "tessera/geometry/raycast.hpp"
#include "tessera/geometry/dsm_grid.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include <Eigen/Dense>
#include <oneapi/tbb/blocked_range.h>
#include <oneapi/tbb/parallel_for.h>

#include "tessera/core/error.hpp"
#include "tessera/raster/crs.hpp"
#include "tessera/raster/gdal_io.hpp"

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
  const DsmGrid grid = read_dsm_grid(path);
  Dsm dsm;
  dsm.zone = grid.zone;
  dsm.dx = grid.dx, dsm.dy = grid.dy;
  dsm.e0 = grid.e0, dsm.n0 = grid.n0;
  const auto src = raster::GdalSource::open(path);
  dsm.heights = Image<float>(grid.width, grid.height);
  // Float reads give NaN at the band's nodata value, whatever the file's type.
  src->read_as(0, grid.extent(), AnyView::of(dsm.heights.view()));
  return dsm;
}

void GapFillOptions::validate() const {
  if (max_gap_cells < 1) fail_input("GapFillOptions.max_gap_cells = ", max_gap_cells, ": must be >= 1");
}

i64 fill_gaps(View<const float> window, View<float> out, const GapFillOptions& options) {
  options.validate();
  const Rect w = window.rect(), o = out.rect();
  TESSERA_ASSERT(o.x >= w.x && o.y >= w.y && o.right() <= w.right() && o.bottom() <= w.bottom(),
                 "fill_gaps: the output rect must lie inside the window");
  // Sum and count of the row and column interpolations per output cell.
  std::vector<double> sum(static_cast<std::size_t>(o.width * o.height), 0.0);
  std::vector<int> count(sum.size(), 0);
  auto add = [&](i64 x, i64 y, double v) {
    if (x < o.x || x >= o.right() || y < o.y || y >= o.bottom()) return;
    const auto k = static_cast<std::size_t>((y - o.y) * o.width + (x - o.x));
    sum[k] += v;
    ++count[k];
  };
  // Bridges the missing runs of one line of the window, cells first .. last
  // (inclusive) of it; at(m) is the m-th cell's value, put(m, v) records v.
  auto bridge = [&](i64 first, i64 last, auto&& at, auto&& put) {
    i64 k = first;
    while (k <= last) {
      if (std::isfinite(at(k))) {
        ++k;
        continue;
      }
      i64 end = k;
      while (end <= last && !std::isfinite(at(end))) ++end;
      // Missing run [k, end): bridge it when both sides are valid and it is short.
      if (k > first && end <= last && end - k <= options.max_gap_cells) {
        const double a = at(k - 1), b = at(end);
        for (i64 m = k; m < end; ++m)
          put(m, a + static_cast<double>(m - (k - 1)) / static_cast<double>(end - (k - 1)) * (b - a));
      }
      k = end;
    }
  };
  for (i64 y = o.y; y < o.bottom(); ++y)
    bridge(w.x, w.right() - 1, [&](i64 x) { return double(window(x, y)); }, [&](i64 x, double v) { add(x, y, v); });
  for (i64 x = o.x; x < o.right(); ++x)
    bridge(w.y, w.bottom() - 1, [&](i64 y) { return double(window(x, y)); }, [&](i64 y, double v) { add(x, y, v); });
  i64 filled = 0;
  for (i64 y = o.y; y < o.bottom(); ++y)
    for (i64 x = o.x; x < o.right(); ++x) {
      const auto k = static_cast<std::size_t>((y - o.y) * o.width + (x - o.x));
      if (std::isfinite(window(x, y))) {
        out(x, y) = window(x, y);
      } else if (count[k] > 0) {
        out(x, y) = static_cast<float>(sum[k] / count[k]);
        ++filled;
      } else {
        out(x, y) = std::numeric_limits<float>::quiet_NaN();
      }
    }
  return filled;
}

i64 fill_gaps(Dsm& dsm, const GapFillOptions& options) {
  const Image<float> original = dsm.heights.clone();
  return fill_gaps(original.view(), dsm.heights.view(), options);
}

void RaycastOptions::validate() const {
  if (!(tolerance_m > 0 && std::isfinite(tolerance_m))) fail_input("RaycastOptions.tolerance_m = ", tolerance_m, ": must be finite and > 0");
  if (!(margin_m >= 0 && std::isfinite(margin_m))) fail_input("RaycastOptions.margin_m = ", margin_m, ": must be finite and >= 0");
  if (!(max_segment_m > 0)) fail_input("RaycastOptions.max_segment_m = ", max_segment_m, ": must be > 0");
  if (!(knot_spacing_m > 0)) fail_input("RaycastOptions.knot_spacing_m = ", knot_spacing_m, ": must be > 0");
  if (!(curve_tolerance_m > 0 && curve_tolerance_m <= 0.01))
    fail_input("RaycastOptions.curve_tolerance_m = ", curve_tolerance_m, ": must be in (0, 0.01] m");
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

const char* to_string(RaycastMethod m) {
  switch (m) {
    case RaycastMethod::Exact: return "exact";
    case RaycastMethod::Cached: return "cached";
  }
  return "unknown";
}

namespace {

// The final bracket of a search: a crossing (Hit), or the ray inside cells
// without data (Gap), found at [lo, hi]; `at` is the height to report (lo for
// a gap found at the bottom of the bracket, the middle otherwise).
struct Bracket {
  RaycastStatus status = RaycastStatus::Miss;
  double lo = 0, hi = 0, at = 0;
  int steps = 0;
};

// The leaf decision of the search, from the clearances h - DSM at the bottom
// and (only when needed) the top of the bracket. Shared by the search and the
// exact confirmation of the Cached method so that both decide alike.
// status Miss means "no crossing here"; at_bottom: report the bracket's
// bottom (a gap found there) rather than its middle.
struct LeafDecision {
  RaycastStatus status = RaycastStatus::Miss;
  bool at_bottom = false;
};
template <class Clearance>
LeafDecision leaf_decision(double lo, double hi, Clearance&& clearance, bool& failed) {
  const double f_lo = clearance(lo);
  if (failed) return {RaycastStatus::LocalizationFailed, false};
  // No data here, yet a valid cell next to it is higher than the ray: the ray
  // is inside a gap (or enters the DSM from outside, below its edge).
  if (std::isnan(f_lo)) return {RaycastStatus::Gap, true};
  if (f_lo > 0) return {RaycastStatus::Miss, false};
  const double f_hi = clearance(hi);
  if (failed) return {RaycastStatus::LocalizationFailed, false};
  return {std::isfinite(f_hi) ? RaycastStatus::Hit : RaycastStatus::Gap, false};
}

// The highest crossing in [bottom, top]. trace(h, e, n) is the cheap position
// of the ray used for the bounds (within `slack` metres of the ray used by
// clearance(h), which returns h - DSM there, NaN without data, and sets
// `failed` when the ray cannot be evaluated). `rate` bounds the horizontal
// metres per metre of height.
template <class Trace, class Clearance>
Bracket search_highest_crossing(const Dsm& dsm, double top, double bottom, double rate, double slack,
                                const RaycastOptions& o, Trace&& trace, Clearance&& clearance, bool& failed) {
  Bracket out;
  const i64 w = dsm.heights.width(), hgt = dsm.heights.height();
  // Highest valid cell value in the cells whose bilinear patches the segment
  // [hi, lo] of the ray can touch: the bilinear surface there is below it.
  auto upper_bound = [&](double hi, double lo) {
    double e1, n1, e2, n2;
    trace(hi, e1, n1);
    trace(lo, e2, n2);
    const double fx1 = (std::min(e1, e2) - slack - dsm.e0) / dsm.dx, fx2 = (std::max(e1, e2) + slack - dsm.e0) / dsm.dx;
    const double fy1 = (std::min(n1, n2) - slack - dsm.n0) / dsm.dy, fy2 = (std::max(n1, n2) + slack - dsm.n0) / dsm.dy;
    const i64 i0 = std::max<i64>(0, static_cast<i64>(std::floor(std::min(fx1, fx2))));
    const i64 i1 = std::min<i64>(w - 1, static_cast<i64>(std::ceil(std::max(fx1, fx2))));
    const i64 j0 = std::max<i64>(0, static_cast<i64>(std::floor(std::min(fy1, fy2))));
    const i64 j1 = std::min<i64>(hgt - 1, static_cast<i64>(std::ceil(std::max(fy1, fy2))));
    double m = -std::numeric_limits<double>::infinity();
    for (i64 j = j0; j <= j1; ++j) {
      const float* row = &dsm.heights(0, j);
      for (i64 i = i0; i <= i1; ++i)
        if (std::isfinite(row[i])) m = std::max(m, double(row[i]));
    }
    return m;
  };
  // Depth-first search of the highest crossing in [lo, hi], upper half first.
  auto search = [&](auto&& self, double hi, double lo) -> bool {
    ++out.steps;
    if (failed) return true;
    if (lo > upper_bound(hi, lo)) return false;  // the ray is above every cell it can touch
    if (hi - lo <= o.tolerance_m) {
      const LeafDecision d = leaf_decision(lo, hi, clearance, failed);
      if (d.status == RaycastStatus::Miss) return false;
      out.status = d.status, out.lo = lo, out.hi = hi, out.at = d.at_bottom ? lo : 0.5 * (hi + lo);
      return true;
    }
    const double mid = 0.5 * (hi + lo);
    return self(self, hi, mid) || self(self, mid, lo);
  };
  // Coarse segments moving at most 8 cells horizontally keep the bounds tight.
  const double cell = std::min(std::abs(dsm.dx), std::abs(dsm.dy));
  const double span = rate > 0 ? std::min(o.max_segment_m, 8 * cell / rate) : o.max_segment_m;
  const int pieces = std::max(1, static_cast<int>(std::ceil((top - bottom) / span)));
  for (int k = 0; k < pieces; ++k) {
    const double hi = top - (top - bottom) * k / pieces, lo = top - (top - bottom) * (k + 1) / pieces;
    if (search(search, hi, lo)) {
      if (failed) out.status = RaycastStatus::LocalizationFailed;
      return out;
    }
  }
  out.status = failed ? RaycastStatus::LocalizationFailed : RaycastStatus::Miss;
  return out;
}

// The exact ray point at height h (easting, northing, lon, lat).
bool exact_point(const RpcModel& rpc, const UtmProjection& utm, double x, double y, double h, const LocalizeOptions& lo,
                 double& e, double& n, double& lon, double& lat) {
  const Localization l = localize(rpc, x, y, h, lo);
  if (!l.ok()) return false;
  lon = l.lon, lat = l.lat;
  const Eigen::Vector2d en = utm.to_grid(l.lon, l.lat);
  e = en.x(), n = en.y();
  return true;
}

// The Exact method (knots every knot_spacing_m, every clearance on the exact ray).
RayHit raycast_exact(const RpcModel& rpc, const Dsm& dsm, const UtmProjection& utm, double x, double y, double top,
                     double bottom, const RaycastOptions& o) {
  RayHit out;
  bool failed = false;
  auto exact = [&](double h, double& e, double& n, double& lon, double& lat) {
    if (!exact_point(rpc, utm, x, y, h, o.localize, e, n, lon, lat)) {
      failed = true;
      return false;
    }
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
  auto clearance = [&](double h) {
    double e, n, lon, lat;
    if (!exact(h, e, n, lon, lat)) return kNaN;
    return h - dsm.sample(e, n);
  };
  // 1 mm: the linearly interpolated ray is within microns of the exact one.
  const Bracket b = search_highest_crossing(dsm, top, bottom, rate, 1e-3, o, interpolated, clearance, failed);
  out.steps = b.steps;
  out.status = b.status;
  if (b.status == RaycastStatus::Hit || b.status == RaycastStatus::Gap) {
    out.h = b.at;
    if (!exact(b.at, out.easting, out.northing, out.lon, out.lat)) out.status = RaycastStatus::LocalizationFailed;
  }
  return out;
}

// The Cached method's ray: easting and northing as cubics in
// t = (h - centre) / half_span, interpolating the exact ray at the four
// Chebyshev nodes t_k = cos((2k + 1) pi / 8).
struct RayCurve {
  static constexpr int kNodes = 4;
  static constexpr int kSamples = kNodes + 1;  // the nodes, then the check point t = 0
  static double node(int k) {
    static const double t[kSamples] = {std::cos(1 * M_PI / 8), std::cos(3 * M_PI / 8), std::cos(5 * M_PI / 8),
                                       std::cos(7 * M_PI / 8), 0.0};
    return t[k];
  }
  double centre = 0, half_span = 1;
  double ce[kNodes] = {}, cn[kNodes] = {};
  double rate = 0;   // bound on horizontal metres per metre of height
  double slack = 0;  // bound on the distance between the curve and its chords over a search segment, plus its error

  void at(double h, double& e, double& n) const {
    const double t = (h - centre) / half_span;
    e = ((ce[3] * t + ce[2]) * t + ce[1]) * t + ce[0];
    n = ((cn[3] * t + cn[2]) * t + cn[1]) * t + cn[0];
  }

  // Fits the cubic to the exact samples (e[k], n[k]) at the node heights and
  // checks it at the fifth sample; false if it is off by more than tolerance.
  bool fit(double top, double bottom, const double* e, const double* n, double tolerance, double max_segment_m) {
    centre = 0.5 * (top + bottom), half_span = 0.5 * (top - bottom);
    // The inverse of the Vandermonde matrix of the nodes, computed once.
    static const Eigen::Matrix4d inverse = [] {
      Eigen::Matrix4d V;
      for (int k = 0; k < kNodes; ++k)
        for (int p = 0; p < kNodes; ++p) V(k, p) = std::pow(node(k), p);
      return Eigen::Matrix4d(V.inverse());
    }();
    const Eigen::Vector4d a = inverse * Eigen::Vector4d(e[0], e[1], e[2], e[3]);
    const Eigen::Vector4d b = inverse * Eigen::Vector4d(n[0], n[1], n[2], n[3]);
    for (int p = 0; p < kNodes; ++p) ce[p] = a[p], cn[p] = b[p];
    double ec, nc;
    at(centre, ec, nc);
    const double error = std::hypot(ec - e[kNodes], nc - n[kNodes]);
    if (!(error <= tolerance)) return false;
    // |d(e, n)/dt| <= |c1| + 2|c2| + 3|c3| and |d2(e, n)/dt2| <= 2|c2| + 6|c3| on [-1, 1].
    const double d1 = std::hypot(std::abs(ce[1]) + 2 * std::abs(ce[2]) + 3 * std::abs(ce[3]),
                                 std::abs(cn[1]) + 2 * std::abs(cn[2]) + 3 * std::abs(cn[3]));
    const double d2 = std::hypot(2 * std::abs(ce[2]) + 6 * std::abs(ce[3]), 2 * std::abs(cn[2]) + 6 * std::abs(cn[3]));
    rate = half_span > 0 ? d1 / half_span : 0.0;
    // A segment of at most max_segment_m of height departs from its chord by
    // at most d2 / half_span^2 * L^2 / 8; the bound also covers the curve's
    // error (the tolerance, with a factor for the points between checks).
    const double L = std::min(max_segment_m, top - bottom);
    slack = (half_span > 0 ? d2 / (half_span * half_span) * L * L / 8 : 0.0) + 4 * tolerance + 1e-6;
    return true;
  }
};

double height_of_sample(int k, double top, double bottom) {
  return 0.5 * (top + bottom) + 0.5 * (top - bottom) * RayCurve::node(k);
}

// The Cached search on a fitted curve (the exact ray confirms its bracket later).
Bracket search_on_curve(const Dsm& dsm, const RayCurve& c, double top, double bottom, const RaycastOptions& o) {
  bool failed = false;
  auto clearance = [&](double h) {
    double e, n;
    c.at(h, e, n);
    return h - dsm.sample(e, n);
  };
  auto trace = [&](double h, double& e, double& n) { c.at(h, e, n); };
  return search_highest_crossing(dsm, top, bottom, c.rate, c.slack, o, trace, clearance, failed);
}

// The exact confirmation of a curve bracket: the exact points at lo and hi
// (el, nl, ...) decide as the search did; the reported point is at b.at.
// Returns false if the exact ray decides differently.
bool confirm_bracket(const Dsm& dsm, const Bracket& b, const double* e, const double* n, const double* lon,
                     const double* lat, RayHit& out) {
  // e[0..2], n[0..2]: exact ray at lo, hi and the middle of the bracket.
  bool failed = false;
  int calls = 0;  // leaf_decision asks for lo, then hi
  auto clearance = [&](double h) {
    const int k = calls++;
    return h - dsm.sample(e[k], n[k]);
  };
  const LeafDecision d = leaf_decision(b.lo, b.hi, clearance, failed);
  const bool at_bottom = b.at == b.lo;
  if (d.status != b.status || d.at_bottom != at_bottom) return false;
  const int k = at_bottom ? 0 : 2;
  out.status = d.status;
  out.h = b.at;
  out.easting = e[k], out.northing = n[k], out.lon = lon[k], out.lat = lat[k];
  out.steps = b.steps;
  return true;
}

// Cached rays for points [begin, end) of x, y; one UtmProjection per call.
void raycast_cached_range(const RpcModel& rpc, const Dsm& dsm, const UtmProjection& utm, const double* x,
                          const double* y, RayHit* hits, std::size_t count, double top, double bottom,
                          const RaycastOptions& o) {
  constexpr int S = RayCurve::kSamples;
  const std::size_t m = count * S;
  // The exact ray at the Chebyshev nodes and the check height, all points at once.
  std::vector<double> xs(m), ys(m), hs(m), lon(m), lat(m);
  std::vector<LocalizeStatus> st(m);
  for (std::size_t i = 0; i < count; ++i)
    for (int k = 0; k < S; ++k) {
      const std::size_t q = i * S + static_cast<std::size_t>(k);
      xs[q] = x[i], ys[q] = y[i], hs[q] = height_of_sample(k, top, bottom);
    }
  localize_many(rpc, xs, ys, hs, lon, lat, st, o.localize);
  // Failed localizations stay NaN and are not projected.
  std::vector<double> e(lon), n(lat);
  {
    std::vector<double> pe, pn;
    std::vector<std::size_t> where;
    for (std::size_t q = 0; q < m; ++q)
      if (st[q] == LocalizeStatus::Converged) pe.push_back(lon[q]), pn.push_back(lat[q]), where.push_back(q);
    utm.to_grid(pe, pn);
    for (std::size_t k = 0; k < where.size(); ++k) e[where[k]] = pe[k], n[where[k]] = pn[k];
  }
  std::vector<Bracket> brackets(count);
  std::vector<char> fallback(count, 0);
  for (std::size_t i = 0; i < count; ++i) {
    bool ok = true;
    for (int k = 0; k < S; ++k) ok = ok && st[i * S + static_cast<std::size_t>(k)] == LocalizeStatus::Converged;
    RayCurve c;
    if (!ok || !c.fit(top, bottom, &e[i * S], &n[i * S], o.curve_tolerance_m, o.max_segment_m)) {
      fallback[i] = 1;
      continue;
    }
    brackets[i] = search_on_curve(dsm, c, top, bottom, o);
  }
  // The exact ray at the brackets (lo, hi, middle) of the rays that found one.
  std::vector<std::size_t> which;
  xs.clear(), ys.clear(), hs.clear();
  for (std::size_t i = 0; i < count; ++i) {
    if (fallback[i]) continue;
    const Bracket& b = brackets[i];
    if (b.status == RaycastStatus::Hit || b.status == RaycastStatus::Gap) {
      which.push_back(i);
      for (double h : {b.lo, b.hi, 0.5 * (b.lo + b.hi)}) xs.push_back(x[i]), ys.push_back(y[i]), hs.push_back(h);
    } else {
      hits[i] = RayHit{};
      hits[i].status = b.status;
      hits[i].steps = b.steps;
    }
  }
  const std::size_t mb = xs.size();
  lon.resize(mb), lat.resize(mb), st.resize(mb);
  localize_many(rpc, xs, ys, hs, lon, lat, st, o.localize);
  e.assign(mb, kNaN), n.assign(mb, kNaN);
  {
    std::vector<double> pe, pn;
    std::vector<std::size_t> where;
    for (std::size_t q = 0; q < mb; ++q)
      if (st[q] == LocalizeStatus::Converged) pe.push_back(lon[q]), pn.push_back(lat[q]), where.push_back(q);
    utm.to_grid(pe, pn);
    for (std::size_t k = 0; k < where.size(); ++k) e[where[k]] = pe[k], n[where[k]] = pn[k];
  }
  for (std::size_t w = 0; w < which.size(); ++w) {
    const std::size_t i = which[w], q = 3 * w;
    const bool ok = st[q] == LocalizeStatus::Converged && st[q + 1] == LocalizeStatus::Converged &&
                    st[q + 2] == LocalizeStatus::Converged;
    RayHit h;
    if (ok && confirm_bracket(dsm, brackets[i], &e[q], &n[q], &lon[q], &lat[q], h)) hits[i] = h;
    else fallback[i] = 1;
  }
  for (std::size_t i = 0; i < count; ++i)
    if (fallback[i]) {
      hits[i] = raycast_exact(rpc, dsm, utm, x[i], y[i], top, bottom, o);
      hits[i].exact_fallback = true;
    }
}

void check_zone(const UtmProjection& utm, const Dsm& dsm) {
  if (!(utm.zone() == dsm.zone))
    fail_input("raycast: the projection is UTM ", utm.zone().name(), " but the DSM is on UTM ", dsm.zone.name());
}

}  // namespace

RayHit raycast(const RpcModel& rpc, const Dsm& dsm, const UtmProjection& utm, double x, double y,
               const RaycastOptions& o) {
  o.validate();
  check_zone(utm, dsm);
  const auto [h_min, h_max] = dsm.height_range();
  const double top = h_max + o.margin_m, bottom = h_min - o.margin_m;
  if (o.method == RaycastMethod::Exact) return raycast_exact(rpc, dsm, utm, x, y, top, bottom, o);
  RayHit out;
  raycast_cached_range(rpc, dsm, utm, &x, &y, &out, 1, top, bottom, o);
  return out;
}

RaycastSummary raycast_many(const RpcModel& rpc, const Dsm& dsm, std::span<const double> x,
                            std::span<const double> y, std::span<RayHit> hits, const RaycastOptions& o) {
  o.validate();
  const std::size_t n = x.size();
  if (y.size() != n || hits.size() != n)
    fail_input("raycast_many: x, y and hits must have the same size (got ", x.size(), ", ", y.size(), ", ",
               hits.size(), ")");
  RaycastSummary s;
  if (n == 0) return s;
  const auto [h_min, h_max] = dsm.height_range();
  const double top = h_max + o.margin_m, bottom = h_min - o.margin_m;
  // Batches of rays: big enough for localize_many's vectorised path, small
  // enough to spread over the threads.
  constexpr std::size_t kBatch = 512;
  const std::size_t batches = (n + kBatch - 1) / kBatch;
  const UtmProjection utm(dsm.zone);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, batches, 1), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t b = r.begin(); b != r.end(); ++b) {
      const std::size_t begin = b * kBatch, count = std::min(kBatch, n - begin);
      if (o.method == RaycastMethod::Exact) {
        for (std::size_t i = begin; i < begin + count; ++i)
          hits[i] = raycast_exact(rpc, dsm, utm, x[i], y[i], top, bottom, o);
      } else {
        raycast_cached_range(rpc, dsm, utm, x.data() + begin, y.data() + begin, hits.data() + begin, count, top,
                             bottom, o);
      }
    }
  });
  for (const RayHit& h : hits) {
    ++s.rays;
    s.exact_fallbacks += h.exact_fallback ? 1 : 0;
    switch (h.status) {
      case RaycastStatus::Hit: ++s.hits; break;
      case RaycastStatus::Gap: ++s.gaps; break;
      case RaycastStatus::Miss: ++s.misses; break;
      case RaycastStatus::LocalizationFailed: ++s.localization_failed; break;
    }
  }
  return s;
}

}  // namespace tessera::geometry
