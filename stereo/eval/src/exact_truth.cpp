#include "tessera/stereo/exact_truth.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <optional>

#include "tessera/core/error.hpp"
#include "tessera/core/image.hpp"
#include "tessera/geometry/crs.hpp"
#include "tessera/geometry/dsm_grid.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "tessera/raster/xy_map.hpp"

namespace tessera::stereo {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr double kBin = 0.001;      // px
constexpr std::size_t kBins = 20000;  // up to 20 px
constexpr std::uint8_t kLabelBuilding = 6;

// A window of a multi-band raster, read whole (NaN outside the raster for floats).
template <class T>
std::vector<Image<T>> read_window(const raster::GdalSource& src, Rect window, int bands) {
  std::vector<Image<T>> out;
  const RasterInfo info = src.info();
  const Rect inside = window.intersect(Rect{0, 0, info.width, info.height});
  for (int b = 0; b < bands; ++b) {
    Image<T> image(window, std::numeric_limits<T>::has_quiet_NaN ? std::numeric_limits<T>::quiet_NaN() : T{});
    if (!inside.empty()) src.read_as(b, inside, AnyView::of(image.view().sub(inside)));
    out.push_back(std::move(image));
  }
  return out;
}

// Bilinear world point at (x, y) of a points window (E, N, h), where the
// four pixels exist and lie on one surface.
bool point_at(const std::vector<Image<double>>& pts, double x, double y, double tolerance, Eigen::Vector3d& p) {
  const double fx = std::floor(x), fy = std::floor(y);
  const auto ix = static_cast<i64>(fx), iy = static_cast<i64>(fy);
  const Rect r = pts[0].rect();
  if (ix < r.x || iy < r.y || ix + 1 >= r.x + r.width || iy + 1 >= r.y + r.height) return false;
  double lo = 1e300, hi = -1e300;
  p.setZero();
  for (int j = 0; j < 2; ++j)
    for (int i = 0; i < 2; ++i) {
      const double w = (i ? x - fx : 1 - (x - fx)) * (j ? y - fy : 1 - (y - fy));
      const double z = pts[2].cview()(ix + i, iy + j);
      if (!std::isfinite(z)) return false;
      lo = std::min(lo, z), hi = std::max(hi, z);
      p += w * Eigen::Vector3d(pts[0].cview()(ix + i, iy + j), pts[1].cview()(ix + i, iy + j), z);
    }
  return hi - lo < tolerance;
}

// The pixel window holding finite (x, y) pairs of a map window, grown by `margin`.
Rect bounds_of(const Image<float>& mx, const Image<float>& my, i64 margin) {
  double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
  const Rect r = mx.rect();
  for (i64 y = r.y; y < r.y + r.height; ++y)
    for (i64 x = r.x; x < r.x + r.width; ++x) {
      const float a = mx.cview()(x, y), b = my.cview()(x, y);
      if (!std::isfinite(a) || !std::isfinite(b)) continue;
      x0 = std::min(x0, double(a)), x1 = std::max(x1, double(a));
      y0 = std::min(y0, double(b)), y1 = std::max(y1, double(b));
    }
  if (x0 > x1) return Rect{};
  const i64 ax = i64(std::floor(x0)) - margin, ay = i64(std::floor(y0)) - margin;
  return Rect{ax, ay, i64(std::ceil(x1)) + margin + 1 - ax, i64(std::ceil(y1)) + margin + 1 - ay};
}

}  // namespace

const geometry::RpcModel& SyntheticTruth::true_rpc(const std::string& id) const {
  const auto it = true_rpcs.find(id);
  if (it == true_rpcs.end()) fail_input("the synthetic truth has no image '", id, "'");
  return it->second;
}

SyntheticTruth read_synthetic_truth(const fs::path& truth_json) {
  std::ifstream in(truth_json);
  if (!in) fail_input(truth_json.string(), ": cannot read the synthetic truth");
  SyntheticTruth t;
  try {
    const json j = json::parse(in);
    t.utm_epsg = j.at("utm_epsg").get<int>();
    for (const json& image : j.at("images")) {
      Metadata md;
      for (const auto& [k, v] : image.at("true_rpc").items()) md.emplace_back(k, v.get<std::string>());
      t.true_rpcs[image.at("id").get<std::string>()] = geometry::rpc_from_metadata(md, truth_json.string());
    }
  } catch (const json::exception& e) {
    fail_input(truth_json.string(), ": not a synthetic AOI's truth.json (", printable(e.what(), 200), ")");
  }
  return t;
}

json ExactTruthComparison::to_json() const {
  return {{"exact_pixels", exact},
          {"with_truth", with_truth},
          {"within_half_px", share_within_half()},
          {"within_1px", share_within_one()},
          {"mean_abs_px", mean_abs_px},
          {"median_abs_px", median_abs_px},
          {"p95_abs_px", p95_abs_px},
          {"max_abs_px", max_abs_px},
          {"roofs", {{"pixels", roofs}, {"mean_abs_px", roofs_mean_abs_px}}},
          {"definition",
           "|D_b - D_exact| on the rectified reference's pixels whose exact correspondence (the renderer's own "
           "world point through the secondary's true RPC) is seen by both images; shares within 0.5 and 1 px "
           "count pixels without D_b as errors"}};
}

ExactTruthComparison compare_with_exact_truth(const RectifiedPair& pair, const fs::path& disp_ref,
                                              const fs::path& ref_points, const fs::path& sec_points,
                                              const geometry::RpcModel& sec_true_rpc, int utm_epsg,
                                              const ExactTruthOptions& options) {
  if (options.tile < 16) fail_input("exact truth option tile = ", options.tile, ": must be >= 16");
  const Rect frame{0, 0, pair.width, pair.height};
  if (!options.exact_disparity.empty() && options.exact_disparity.rect() != frame)
    fail_input("exact truth option exact_disparity: a view of ", options.exact_disparity.rect(),
               ", the rectified frame is ", frame);
  if (!options.on_roof.empty() && options.on_roof.rect() != frame)
    fail_input("exact truth option on_roof: a view of ", options.on_roof.rect(), ", the rectified frame is ", frame);
  if (!options.exact_disparity.empty()) options.exact_disparity.fill(std::numeric_limits<float>::quiet_NaN());
  if (!options.on_roof.empty()) options.on_roof.fill(0);
  const auto ref_map = raster::GdalSource::open(pair.ref_map());
  const auto sec_inv = raster::GdalSource::open(pair.sec_invmap());
  const auto disparity = raster::GdalSource::open(disp_ref);
  const auto ref_pts = raster::GdalSource::open(ref_points);
  const auto sec_pts = raster::GdalSource::open(sec_points);
  const RasterInfo di = disparity->info();
  if (di.width != pair.width || di.height != pair.height)
    fail_input(disp_ref.string(), ": ", di.width, " x ", di.height, ", the rectified frame is ", pair.width, " x ",
               pair.height);
  for (const auto* p : {ref_pts.get(), sec_pts.get()})
    if (p->info().bands < 3) fail_input(p->describe(), ": a points raster has 3 bands (E, N, h)");
  std::unique_ptr<raster::GdalSource> labels;
  geometry::DsmGrid label_grid;
  if (!options.labels.empty()) {
    labels = raster::GdalSource::open(options.labels);
    label_grid = geometry::read_dsm_grid(options.labels);
  }
  const geometry::UtmProjection utm(geometry::utm_zone_from_epsg(utm_epsg));

  ExactTruthComparison c;
  c.histogram.assign(kBins, 0);
  double sum = 0, roofs_sum = 0;
  const i64 t = options.tile;
  for (i64 ty = 0; ty < pair.height; ty += t)
    for (i64 tx = 0; tx < pair.width; tx += t) {
      const Rect tile{tx, ty, std::min(t, pair.width - tx), std::min(t, pair.height - ty)};
      auto map = read_window<float>(*ref_map, tile, 2);
      const Rect ref_window = bounds_of(map[0], map[1], 2);
      if (ref_window.empty()) continue;
      const auto d = read_window<float>(*disparity, tile, 1);
      const auto rp = read_window<double>(*ref_pts, ref_window, 3);
      // The tile's world points and where the secondary's true RPC sees them.
      struct Hit {
        i64 x, y;
        Eigen::Vector3d p;
        Eigen::Vector2d q;
      };
      std::vector<Hit> hits;
      double qx0 = 1e300, qy0 = 1e300, qx1 = -1e300, qy1 = -1e300;
      std::optional<geometry::LocalUtmModel> local;  // of the tile's first point: the tile spans far less than 300 m
      for (i64 y = tile.y; y < tile.y + tile.height; ++y)
        for (i64 x = tile.x; x < tile.x + tile.width; ++x) {
          Eigen::Vector3d p;
          if (!point_at(rp, map[0].cview()(x, y), map[1].cview()(x, y), options.surface_tolerance_m, p)) continue;
          if (!local) {
            const Eigen::Vector2d ll0 = utm.to_geodetic(p.x(), p.y());
            local = utm.local_model(ll0.x(), ll0.y());
          }
          const Eigen::Vector2d ll = local->to_geodetic(p.x(), p.y());
          const Eigen::Vector2d q = sec_true_rpc.project(ll.x(), ll.y(), p.z());
          if (!q.allFinite()) continue;
          hits.push_back({x, y, p, q});
          qx0 = std::min(qx0, q.x()), qx1 = std::max(qx1, q.x());
          qy0 = std::min(qy0, q.y()), qy1 = std::max(qy1, q.y());
        }
      if (hits.empty()) continue;
      const Rect sec_window{i64(std::floor(qx0)) - 2, i64(std::floor(qy0)) - 2, i64(std::ceil(qx1)) - i64(std::floor(qx0)) + 5,
                            i64(std::ceil(qy1)) - i64(std::floor(qy0)) + 5};
      const auto sp = read_window<double>(*sec_pts, sec_window, 3);
      const auto inv = read_window<float>(*sec_inv, sec_window, 2);
      std::vector<Image<std::uint8_t>> lab;
      Rect label_window;
      if (labels) {
        double e0 = 1e300, n0 = 1e300, e1 = -1e300, n1 = -1e300;
        for (const Hit& h : hits)
          e0 = std::min(e0, h.p.x()), e1 = std::max(e1, h.p.x()), n0 = std::min(n0, h.p.y()), n1 = std::max(n1, h.p.y());
        const Eigen::Vector2d a = label_grid.cell_of(e0, n1), b = label_grid.cell_of(e1, n0);
        label_window = Rect{i64(std::floor(std::min(a.x(), b.x()))) - 1, i64(std::floor(std::min(a.y(), b.y()))) - 1,
                            i64(std::abs(b.x() - a.x())) + 4, i64(std::abs(b.y() - a.y())) + 4};
        lab = read_window<std::uint8_t>(*labels, label_window, 1);
      }
      for (const Hit& h : hits) {
        Eigen::Vector3d seen;
        if (!point_at(sp, h.q.x(), h.q.y(), options.surface_tolerance_m, seen) || (seen - h.p).norm() > options.surface_tolerance_m)
          continue;  // occluded in the secondary, or outside it
        const auto q = raster::sample_map_bilinear(inv[0].cview(), inv[1].cview(), h.q.x(), h.q.y());
        if (!std::isfinite(q[0])) continue;
        ++c.exact;
        bool roof = false;
        if (labels) {
          const Eigen::Vector2d cell = label_grid.cell_of(h.p.x(), h.p.y());
          const i64 ci = std::lround(cell.x()), cj = std::lround(cell.y());
          roof = label_window.contains(ci, cj) && lab[0].cview()(ci, cj) == kLabelBuilding;
        }
        if (!options.exact_disparity.empty()) options.exact_disparity(h.x, h.y) = static_cast<float>(q[0] - double(h.x));
        if (!options.on_roof.empty()) options.on_roof(h.x, h.y) = roof;
        const float db = d[0].cview()(h.x, h.y);
        if (!std::isfinite(db)) continue;
        ++c.with_truth;
        const double err = std::abs(double(db) - (q[0] - double(h.x)));
        sum += err;
        c.max_abs_px = std::max(c.max_abs_px, err);
        if (err <= 0.5) ++c.within_half;
        if (err <= 1.0) ++c.within_one;
        ++c.histogram[std::min(kBins - 1, std::size_t(err / kBin))];
        if (roof) ++c.roofs, roofs_sum += err;
      }
    }
  if (c.with_truth > 0) {
    c.mean_abs_px = sum / double(c.with_truth);
    const auto quantile = [&](double f) {
      const i64 target = i64(std::ceil(f * double(c.with_truth)));
      i64 seen = 0;
      for (std::size_t b = 0; b < kBins; ++b)
        if ((seen += c.histogram[b]) >= target) return (double(b) + 0.5) * kBin;
      return double(kBins) * kBin;
    };
    c.median_abs_px = quantile(0.5);
    c.p95_abs_px = quantile(0.95);
  }
  if (c.roofs > 0) c.roofs_mean_abs_px = roofs_sum / double(c.roofs);
  return c;
}

}  // namespace tessera::stereo
