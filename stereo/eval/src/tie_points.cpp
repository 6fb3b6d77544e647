#include "tessera/stereo/tie_points.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>

#include "tessera/core/error.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "tessera/raster/xy_map.hpp"

namespace tessera::stereo {
namespace {

namespace fs = std::filesystem;

bool four_numbers(std::string line, TiePoint& p) {
  std::replace(line.begin(), line.end(), ',', ' ');
  std::istringstream in(line);
  double v[4];
  for (double& x : v)
    if (!(in >> x) || !std::isfinite(x)) return false;
  std::string rest;
  if (in >> rest) return false;
  p = {v[0], v[1], v[2], v[3]};
  return true;
}

// A 2-band map window around (x, y) read from `map`, sampled bilinearly.
std::array<double, 2> sample(const RasterSource& map, double x, double y) {
  const RasterInfo info = map.info();
  const i64 x0 = static_cast<i64>(std::floor(x)), y0 = static_cast<i64>(std::floor(y));
  const Rect w = Rect{x0, y0, 2, 2}.intersect(Rect{0, 0, info.width, info.height});
  if (w.width < 1 || w.height < 1) return {NAN, NAN};
  Image<float> mx(w), my(w);
  map.read(0, w, AnyView::of(mx.view()));
  map.read(1, w, AnyView::of(my.view()));
  return raster::sample_map_bilinear(mx.cview(), my.cview(), x, y);
}

}  // namespace

std::vector<TiePoint> read_tie_points(const fs::path& csv) {
  std::ifstream in(csv);
  if (!in) fail_input("tie points: cannot read '", csv.string(), "'");
  std::vector<TiePoint> points;
  std::string line;
  int number = 0;
  bool first = true;
  while (std::getline(in, line)) {
    ++number;
    const auto start = line.find_first_not_of(" \t\r");
    if (start == std::string::npos || line[start] == '#') continue;
    TiePoint p;
    if (four_numbers(line, p)) {
      points.push_back(p);
    } else if (!first) {
      fail_input("tie points '", csv.string(), "' line ", number,
                 ": expected four numbers x_ref, y_ref, x_sec, y_sec, found '", line, "'");
    }
    first = false;
  }
  if (points.empty()) fail_input("tie points '", csv.string(), "' holds no point");
  return points;
}

TiePointCheck check_tie_points(const RectifiedPair& pair, const fs::path& disp_ref, const std::vector<TiePoint>& points) {
  const auto ref_inv = raster::GdalSource::open(pair.ref_invmap()), sec_inv = raster::GdalSource::open(pair.sec_invmap());
  const auto truth = raster::GdalSource::open(disp_ref);
  if (truth->info().width != pair.width || truth->info().height != pair.height)
    fail_input("tie points: '", disp_ref.string(), "' is not of the rectified frame (", pair.width, " x ", pair.height, ")");
  TiePointCheck c;
  double sum_dy = 0;
  for (const TiePoint& t : points) {
    ++c.points;
    const auto p = sample(*ref_inv, t.x_ref, t.y_ref), q = sample(*sec_inv, t.x_sec, t.y_sec);
    if (!std::isfinite(p[0]) || !std::isfinite(q[0])) {
      ++c.outside;
      continue;
    }
    // D_b at p, bilinear over its four pixels.
    const i64 x0 = static_cast<i64>(std::floor(p[0])), y0 = static_cast<i64>(std::floor(p[1]));
    const Rect w{x0, y0, 2, 2};
    if (x0 < 0 || y0 < 0 || x0 + 1 >= pair.width || y0 + 1 >= pair.height) {
      ++c.outside;
      continue;
    }
    Image<float> d(w);
    truth->read(0, w, AnyView::of(d.view()));
    const double fx = p[0] - static_cast<double>(x0), fy = p[1] - static_cast<double>(y0);
    const double db = (1 - fy) * ((1 - fx) * d(x0, y0) + fx * d(x0 + 1, y0)) + fy * ((1 - fx) * d(x0, y0 + 1) + fx * d(x0 + 1, y0 + 1));
    if (!std::isfinite(db)) {
      ++c.without_truth;
      continue;
    }
    c.errors.push_back(std::abs(db - (q[0] - p[0])));
    sum_dy += std::abs(q[1] - p[1]);
  }
  c.histogram.assign(c.histogram_edges.size(), 0);
  if (!c.errors.empty()) {
    std::vector<double> sorted = c.errors;
    std::sort(sorted.begin(), sorted.end());
    double sum = 0;
    for (const double e : sorted) {
      sum += e;
      const auto k = std::upper_bound(c.histogram_edges.begin(), c.histogram_edges.end(), e) - c.histogram_edges.begin() - 1;
      ++c.histogram[static_cast<std::size_t>(std::max<std::ptrdiff_t>(0, k))];
    }
    const auto n = sorted.size();
    c.mean = sum / static_cast<double>(n);
    c.median = n % 2 ? sorted[n / 2] : 0.5 * (sorted[n / 2 - 1] + sorted[n / 2]);
    c.p90 = sorted[static_cast<std::size_t>(std::floor(0.9 * static_cast<double>(n - 1)))];
    c.max = sorted.back();
    c.mean_abs_dy = sum_dy / static_cast<double>(n);
  }
  return c;
}

nlohmann::json TiePointCheck::to_json() const {
  return {{"points", points},
          {"compared", errors.size()},
          {"outside", outside},
          {"without_truth", without_truth},
          {"mean_px", mean},
          {"median_px", median},
          {"p90_px", p90},
          {"max_px", max},
          {"mean_abs_dy_px", mean_abs_dy},
          {"histogram_edges_px", histogram_edges},
          {"histogram", histogram},
          {"definition", "|D_b(p) - (q_x - p_x)|, p and q the tie point's ends through the inverse maps"}};
}

}  // namespace tessera::stereo
