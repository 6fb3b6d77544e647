#include "tessera/stereo/ground_truth.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <vector>

#include "tessera/core/atomic_file.hpp"
#include "tessera/core/chip_file.hpp"
#include "tessera/core/error.hpp"
#include "tessera/core/timer.hpp"
#include "tessera/geometry/crs.hpp"
#include "tessera/geometry/ray_march.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "tessera/raster/xy_map.hpp"
#include "tessera/stereo/dsm_files.hpp"
#include "truth_files.hpp"

namespace tessera::stereo {
namespace {

namespace fs = std::filesystem;
using geometry::RayLattice;
constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

// A lattice node: the ray in LiDAR cells (top cx, cy, bottom cx, cy), then
// its lon/lat at the top and at the bottom.
using TruthLattice = RayLattice<8>;
using Node = TruthLattice::Node;

// What every tile of one direction shares.
struct Direction {
  const geometry::RpcModel& from_rpc;
  const geometry::RpcModel& to_rpc;
  const geometry::DsmGrid& grid;
  geometry::UtmProjection utm;
  double h_bottom, h_top;
  double sign;  // +1: D = q_x - p_x (from the reference); -1: D = p_x - q_x
  i64 from_width, from_height;  // of the unrectified `from` image

  // Whether a map value lies on the `from` image (within its outer pixel edges).
  bool on_image(double u, double v) const {
    return u >= -0.5 && v >= -0.5 && u <= static_cast<double>(from_width) - 0.5 &&
           v <= static_cast<double>(from_height) - 0.5;
  }

  // The exact ray of `from` image point (x, y); NaN when the RPC cannot be
  // inverted there. chord_error_m: the chord's distance from the RPC's ray at
  // the middle height (m), or NaN.
  Node exact(double x, double y, double* chord_error_m = nullptr) const {
    Node n;
    Eigen::Vector2d cells[3];
    const double heights[3] = {h_top, h_bottom, 0.5 * (h_top + h_bottom)};
    for (int k = 0; k < (chord_error_m ? 3 : 2); ++k) {
      const geometry::Localization g = geometry::localize(from_rpc, x, y, heights[k]);
      if (!g.ok()) {
        n.setConstant(kNan);
        if (chord_error_m) *chord_error_m = kNan;
        return n;
      }
      const Eigen::Vector2d en = utm.to_grid(g.lon, g.lat);
      cells[k] = grid.cell_of(en.x(), en.y());
      if (k < 2) n[4 + 2 * k] = g.lon, n[5 + 2 * k] = g.lat;
    }
    n.head<2>() = cells[0];
    n.segment<2>(2) = cells[1];
    if (chord_error_m) {
      const Eigen::Vector2d chord = 0.5 * (cells[0] + cells[1]) - cells[2];
      *chord_error_m = std::hypot(chord.x() * grid.dx, chord.y() * grid.dy);
    }
    return n;
  }
};

// The plan of a tile: where its map values lie in the `from` image (the
// lattice's box), with the LiDAR and inverse-map windows.
struct TruthPlan : TilePlan {
  bool any = false;
  double x0 = 0, y0 = 0, x1 = 0, y1 = 0;
};

TruthPlan plan_tile(const Direction& d, View<const float> mx, View<const float> my, const RasterInfo& to_info) {
  TruthPlan plan;
  plan.windows = {Rect{}, Rect{}, Rect{}, Rect{}};
  double x0 = std::numeric_limits<double>::infinity(), y0 = x0, x1 = -x0, y1 = -x0;
  const Rect r = mx.rect();
  for (i64 y = r.y; y < r.bottom(); ++y)
    for (i64 x = r.x; x < r.right(); ++x) {
      const double u = mx(x, y), v = my(x, y);
      if (!d.on_image(u, v)) continue;
      x0 = std::min(x0, u), x1 = std::max(x1, u), y0 = std::min(y0, v), y1 = std::max(y1, v);
    }
  if (!(x0 <= x1)) return plan;
  plan.x0 = x0, plan.y0 = y0, plan.x1 = x1, plan.y1 = y1;
  // The lattice's outer nodes bound the rays of every pixel inside (the
  // pixel-to-ray map is smooth and nearly affine over a tile): their cells
  // give the LiDAR window and their projections the inverse-map window.
  const std::vector<double> nx = TruthLattice::nodes_covering(x0, x1), ny = TruthLattice::nodes_covering(y0, y1);
  double c0 = std::numeric_limits<double>::infinity(), r0 = c0, c1 = -c0, r1 = -c0;
  double q0 = c0, s0 = c0, q1 = -c0, s1 = -c0;
  auto add = [&](double x, double y) {
    const Node n = d.exact(x, y);
    if (!n.allFinite()) return;
    for (int k = 0; k < 2; ++k) {
      c0 = std::min(c0, n[2 * k]), c1 = std::max(c1, n[2 * k]);
      r0 = std::min(r0, n[2 * k + 1]), r1 = std::max(r1, n[2 * k + 1]);
      const Eigen::Vector2d q = d.to_rpc.project(n[4 + 2 * k], n[5 + 2 * k], k == 0 ? d.h_top : d.h_bottom);
      q0 = std::min(q0, q.x()), q1 = std::max(q1, q.x()), s0 = std::min(s0, q.y()), s1 = std::max(s1, q.y());
    }
  };
  for (const double x : nx) add(x, ny.front()), add(x, ny.back());
  for (std::size_t j = 1; j + 1 < ny.size(); ++j) add(nx.front(), ny[j]), add(nx.back(), ny[j]);
  if (!(c0 <= c1)) return plan;
  auto grown = [](double a0, double a1, double b0, double b1, i64 margin) {
    const i64 ix0 = static_cast<i64>(std::floor(a0)) - margin, iy0 = static_cast<i64>(std::floor(b0)) - margin;
    const i64 ix1 = static_cast<i64>(std::ceil(a1)) + margin, iy1 = static_cast<i64>(std::ceil(b1)) + margin;
    return Rect{ix0, iy0, ix1 - ix0 + 1, iy1 - iy0 + 1};
  };
  plan.windows[1] = grown(c0, c1, r0, r1, 4);
  plan.windows[2] = grown(q0, q1, s0, s1, 4).intersect(Rect{0, 0, to_info.width, to_info.height});
  plan.windows[3] = plan.windows[1];  // the building mask, on the LiDAR's grid
  plan.any = !plan.windows[2].empty();
  if (!plan.any) plan.windows = {Rect{}, Rect{}, Rect{}, Rect{}};
  return plan;
}

TruthDirectionSummary run_tile(const Direction& d, const TruthPlan& plan, const TileInputs& in, const TileOutputs& out) {
  TruthDirectionSummary s;
  const View<const float> mx = in.get<float>(0, 0), my = in.get<float>(0, 1);
  const View<float> disparity = out.get<float>(0), dy = out.get<float>(1);
  disparity.fill(std::numeric_limits<float>::quiet_NaN());
  dy.fill(std::numeric_limits<float>::quiet_NaN());
  const bool with_mask = out.ports() > 2;
  const View<std::uint8_t> mask = with_mask ? out.get<std::uint8_t>(2) : View<std::uint8_t>();
  if (with_mask) mask.fill(0);
  if (!plan.any) return s;
  const View<const std::uint8_t> buildings = with_mask ? in.get<std::uint8_t>(3) : View<const std::uint8_t>();
  const geometry::DsmSurface dsm{in.get<float>(1)};
  const geometry::BlockMax blocks(in.get<float>(1));
  const View<const float> ix = in.get<float>(2, 0), iy = in.get<float>(2, 1);
  double chord = 0;
  const TruthLattice lattice(TruthLattice::nodes_covering(plan.x0, plan.x1), TruthLattice::nodes_covering(plan.y0, plan.y1),
                             [&](double x, double y) {
                               double e = 0;
                               const Node n = d.exact(x, y, &e);
                               if (std::isfinite(e)) chord = std::max(chord, e);
                               return n;
                             });
  s.max_chord_error_m = chord;
  const double span = d.h_top - d.h_bottom;
  double dmin = std::numeric_limits<double>::infinity(), dmax = -dmin;
  const Rect core = disparity.rect();
  for (i64 y = core.y; y < core.bottom(); ++y)
    for (i64 x = core.x; x < core.right(); ++x) {
      const double u = mx(x, y), v = my(x, y);
      if (!d.on_image(u, v)) continue;
      ++s.pixels;
      const geometry::PixelRay<8> ray = lattice.ray(lattice.locate_x(u), lattice.locate_y(v));
      const Node& n = ray.cells;
      if (!n.allFinite()) {
        ++s.localization_failed;
        continue;
      }
      const geometry::SurfaceHit hit = geometry::march_to_surface(n.head<4>(), dsm, blocks, d.h_top, span);
      if (hit.gap) {
        ++s.gaps;
        continue;
      }
      if (!hit.met()) {
        ++s.misses;
        continue;
      }
      if (with_mask) {
        const i64 ci = std::lround(hit.cx), cj = std::lround(hit.cy);  // the cell nearest the hit
        if (buildings.rect().contains(ci, cj) && buildings(ci, cj) != 0) {
          mask(x, y) = 255;
          ++s.building_pixels;
        }
      }
      const double lon = n[4] + hit.s * (n[6] - n[4]), lat = n[5] + hit.s * (n[7] - n[5]);
      const Eigen::Vector2d q_image = d.to_rpc.project(lon, lat, hit.h);
      const auto q = raster::sample_map_bilinear(ix, iy, q_image.x(), q_image.y());
      if (!std::isfinite(q[0]) || !std::isfinite(q[1])) {
        ++s.outside;
        continue;
      }
      const double D = d.sign * (q[0] - static_cast<double>(x)), Dy = d.sign * (q[1] - static_cast<double>(y));
      disparity(x, y) = static_cast<float>(D);
      dy(x, y) = static_cast<float>(Dy);
      ++s.truths;
      dmin = std::min(dmin, D), dmax = std::max(dmax, D);
      s.sum_abs_dy += std::abs(Dy);
      s.max_abs_dy = std::max(s.max_abs_dy, std::abs(Dy));
    }
  if (s.truths) s.disparity_min = dmin, s.disparity_max = dmax;
  return s;
}

// Both directions' LRRL counts, as one kernel summary.
struct LrrlPair {
  LrrlSummary ref, sec;
  void operator+=(const LrrlPair& o) {
    ref.checked += o.ref.checked, ref.kept += o.ref.kept, ref.removed += o.ref.removed;
    sec.checked += o.sec.checked, sec.kept += o.sec.kept, sec.removed += o.sec.removed;
  }
};

// One direction's check of a tile: `own` over the core, `other` over the
// window; the counterpart of pixel (x, y) is (round(x + sign * D), y).
void check_direction(View<const float> own, View<const float> other, double sign, double threshold, View<float> kept,
                     View<std::uint8_t> code, LrrlSummary& s) {
  const Rect core = kept.rect(), window = other.rect();
  for (i64 y = core.y; y < core.bottom(); ++y)
    for (i64 x = core.x; x < core.right(); ++x) {
      const double D = own(x, y);
      kept(x, y) = std::numeric_limits<float>::quiet_NaN();
      if (!std::isfinite(D)) {
        code(x, y) = kLrrlNoTruth;
        continue;
      }
      ++s.checked;
      const i64 cx = static_cast<i64>(std::lround(static_cast<double>(x) + sign * D));
      const double other_d = window.contains(cx, y) ? double(other(cx, y)) : kNan;
      if (std::isfinite(other_d) && std::abs(D - other_d) <= threshold) {
        kept(x, y) = static_cast<float>(D);
        code(x, y) = kLrrlKept;
        ++s.kept;
      } else {
        code(x, y) = kLrrlRemoved;
        ++s.removed;
      }
    }
}

nlohmann::json direction_json(const TruthDirectionSummary& s, const LrrlSummary& l) {
  return {{"pixels", s.pixels},
          {"truths", s.truths},
          {"gaps", s.gaps},
          {"misses", s.misses},
          {"outside", s.outside},
          {"localization_failed", s.localization_failed},
          {"max_chord_error_m", s.max_chord_error_m},
          {"disparity_range", {s.disparity_min, s.disparity_max}},
          {"mean_abs_dy_px", s.truths ? s.sum_abs_dy / static_cast<double>(s.truths) : 0.0},
          {"max_abs_dy_px", s.max_abs_dy},
          {"lrrl", {{"checked", l.checked}, {"kept", l.kept}, {"removed", l.removed},
                    {"removed_fraction", l.removed_fraction()}}}};
}

// The exact check (GroundTruthOptions::exact_check_rays): reference pixels on
// a lattice over the central block of the frame, their rays cast with
// geometry::raycast_many (Exact) onto the filled LiDAR's window they need,
// projected like the fast method's; compared with the fast raw D_b.
ExactCheckSummary check_against_exact(const RectifiedPair& pair, const RasterSource& ref_map,
                                      const RasterSource& sec_invmap, const ChipFile& filled,
                                      const geometry::DsmGrid& grid, const ChipFile& raw_ref, double h_bottom,
                                      double h_top, i64 rays) {
  ExactCheckSummary c;
  const i64 side = std::min<i64>({1024, pair.width, pair.height});
  const Rect block{(pair.width - side) / 2, (pair.height - side) / 2, side, side};
  const i64 step = std::max<i64>(1, static_cast<i64>(std::floor(static_cast<double>(side) / std::sqrt(static_cast<double>(rays)))));
  Image<float> mx(block), my(block), fast(block);
  ref_map.read(0, block, AnyView::of(mx.view()));
  ref_map.read(1, block, AnyView::of(my.view()));
  raw_ref.read(0, block, AnyView::of(fast.view()));
  std::vector<double> px, py;
  std::vector<i64> rx, ry;
  const double w = static_cast<double>(pair.reference.width), h = static_cast<double>(pair.reference.height);
  for (i64 y = block.y; y < block.bottom(); y += step)
    for (i64 x = block.x; x < block.right(); x += step)
      if (mx(x, y) >= -0.5 && my(x, y) >= -0.5 && mx(x, y) <= w - 0.5 && my(x, y) <= h - 0.5 &&
          static_cast<i64>(px.size()) < rays) {
        px.push_back(mx(x, y)), py.push_back(my(x, y)), rx.push_back(x), ry.push_back(y);
      }
  if (px.empty()) return c;
  // The LiDAR window of these rays: their cells at the LiDAR's extreme heights.
  const geometry::UtmProjection utm(grid.zone);
  double c0 = std::numeric_limits<double>::infinity(), r0 = c0, c1 = -c0, r1 = -c0;
  // The rays' reach between the heights the fast rays span (the LiDAR's range).
  for (const double hh : {h_bottom, h_top})
    for (std::size_t k = 0; k < px.size(); ++k) {
      const geometry::Localization g = geometry::localize(pair.reference.rpc, px[k], py[k], hh);
      if (!g.ok()) continue;
      const Eigen::Vector2d en = utm.to_grid(g.lon, g.lat);
      const Eigen::Vector2d cell = grid.cell_of(en.x(), en.y());
      c0 = std::min(c0, cell.x()), c1 = std::max(c1, cell.x()), r0 = std::min(r0, cell.y()), r1 = std::max(r1, cell.y());
    }
  const Rect window = Rect{static_cast<i64>(std::floor(c0)) - 16, static_cast<i64>(std::floor(r0)) - 16,
                           static_cast<i64>(std::ceil(c1 - c0)) + 33, static_cast<i64>(std::ceil(r1 - r0)) + 33}
                          .intersect(grid.extent());
  if (window.empty()) return c;
  geometry::Dsm dsm;
  dsm.zone = grid.zone, dsm.dx = grid.dx, dsm.dy = grid.dy;
  dsm.e0 = grid.easting(static_cast<double>(window.x)), dsm.n0 = grid.northing(static_cast<double>(window.y));
  dsm.heights = Image<float>(window.width, window.height);
  Image<float> part(window);
  filled.read(0, window, AnyView::of(part.view()));
  for (i64 y = 0; y < window.height; ++y)
    for (i64 x = 0; x < window.width; ++x) dsm.heights(x, y) = part(window.x + x, window.y + y);
  std::vector<geometry::RayHit> hits(px.size());
  geometry::RaycastOptions ro;
  ro.method = geometry::RaycastMethod::Exact;
  const Stopwatch exact_time;
  geometry::raycast_many(pair.reference.rpc, dsm, px, py, hits, ro);
  c.exact_rays_per_second = static_cast<double>(hits.size()) / std::max(1e-9, exact_time.seconds());
  // The secondary's inverse map over where the hits project.
  std::vector<Eigen::Vector2d> q_image(hits.size(), Eigen::Vector2d(kNan, kNan));
  double q0 = std::numeric_limits<double>::infinity(), s0 = q0, q1 = -q0, s1 = -q0;
  for (std::size_t k = 0; k < hits.size(); ++k)
    if (hits[k].ok()) {
      q_image[k] = pair.secondary.rpc.project(hits[k].lon, hits[k].lat, hits[k].h);
      q0 = std::min(q0, q_image[k].x()), q1 = std::max(q1, q_image[k].x());
      s0 = std::min(s0, q_image[k].y()), s1 = std::max(s1, q_image[k].y());
    }
  Rect inv_window;
  if (q0 <= q1)
    inv_window = Rect{static_cast<i64>(std::floor(q0)) - 1, static_cast<i64>(std::floor(s0)) - 1,
                      static_cast<i64>(std::ceil(q1 - q0)) + 3, static_cast<i64>(std::ceil(s1 - s0)) + 3}
                     .intersect(Rect{0, 0, pair.secondary.width, pair.secondary.height});
  Image<float> ix(inv_window), iy(inv_window);
  if (!inv_window.empty()) {
    sec_invmap.read(0, inv_window, AnyView::of(ix.view()));
    sec_invmap.read(1, inv_window, AnyView::of(iy.view()));
  }
  double sum = 0;
  for (std::size_t k = 0; k < hits.size(); ++k) {
    ++c.rays;
    const double f = fast(rx[k], ry[k]);
    double e = kNan;
    if (hits[k].ok() && !inv_window.empty()) {
      const auto q = raster::sample_map_bilinear(ix.cview(), iy.cview(), q_image[k].x(), q_image[k].y());
      e = q[0] - static_cast<double>(rx[k]);
    }
    if (std::isfinite(f) && std::isfinite(e)) {
      ++c.both;
      const double d = std::abs(f - e);
      sum += d;
      c.max_abs_difference_px = std::max(c.max_abs_difference_px, d);
    } else if (std::isfinite(f)) {
      ++c.only_fast;
    } else if (std::isfinite(e)) {
      ++c.only_exact;
    }
  }
  if (c.both) c.mean_abs_difference_px = sum / static_cast<double>(c.both);
  return c;
}


}  // namespace

void LidarGapSummary::operator+=(const LidarGapSummary& o) {
  filled += o.filled, valid += o.valid;
  h_min = std::min(h_min, o.h_min), h_max = std::max(h_max, o.h_max);
}

LidarGapSummary bridge_lidar_gaps(const RasterSource& lidar, RasterSink& out, const geometry::GapFillOptions& gaps,
                              const StreamOptions& stream_options) {
  const Kernel<LidarGapSummary> kernel{
      .spec = {.name = "truth_lidar_gaps",
               .halo = gaps.max_gap_cells + 1,
               .inputs = {{.name = "lidar", .edge = EdgePolicy::Nodata}},
               .outputs = {{.name = "filled"}}},
      .run = [gaps](const auto&, const TileInputs& in, const TileOutputs& o) {
        const View<float> v = o.get<float>(0);
        LidarGapSummary s;
        s.filled = geometry::fill_gaps(in.get<float>(0), v, gaps);
        for (i64 y = v.y0(); y < v.rect().bottom(); ++y)
          for (i64 x = v.x0(); x < v.rect().right(); ++x)
            if (std::isfinite(v(x, y))) {
              ++s.valid;
              s.h_min = std::min(s.h_min, double(v(x, y))), s.h_max = std::max(s.h_max, double(v(x, y)));
            }
        return s;
      }};
  return stream(kernel, {&lidar}, {&out}, stream_options).summary;
}


void TruthDirectionSummary::operator+=(const TruthDirectionSummary& o) {
  if (o.truths) {
    disparity_min = truths ? std::min(disparity_min, o.disparity_min) : o.disparity_min;
    disparity_max = truths ? std::max(disparity_max, o.disparity_max) : o.disparity_max;
  }
  building_pixels += o.building_pixels;
  pixels += o.pixels, truths += o.truths, gaps += o.gaps, misses += o.misses, outside += o.outside;
  localization_failed += o.localization_failed;
  max_chord_error_m = std::max(max_chord_error_m, o.max_chord_error_m);
  sum_abs_dy += o.sum_abs_dy;
  max_abs_dy = std::max(max_abs_dy, o.max_abs_dy);
}

void GroundTruthOptions::validate() const {
  gaps.validate();
  if (!(lrrl_threshold_px > 0 && lrrl_threshold_px <= 100))
    fail_input("ground truth option lrrl_threshold_px = ", lrrl_threshold_px, ": must lie in (0, 100] px");
  if (!(height_margin_m >= 0 && height_margin_m <= 1000))
    fail_input("ground truth option height_margin_m = ", height_margin_m, ": must lie in [0, 1000] m");
  if (exact_check_rays < 0 || exact_check_rays > 10'000'000)
    fail_input("ground truth option exact_check_rays = ", exact_check_rays, ": must lie in [0, 10000000]");
  stream.validate();
}

TruthDirectionSummary truth_disparity(const RasterSource& from_map, const geometry::RpcModel& from_rpc,
                                      i64 from_width, i64 from_height, const RasterSource& lidar, const geometry::DsmGrid& grid,
                                      const geometry::RpcModel& to_rpc, const RasterSource& to_invmap,
                                      bool from_reference, double h_bottom, double h_top, RasterSink& disparity,
                                      RasterSink& dy, const StreamOptions& stream_options,
                                      const RasterSource* building_mask, RasterSink* mask) {
  if ((building_mask == nullptr) != (mask == nullptr))
    fail_input("ground truth: a building mask input needs a mask output and the other way round");
  if (!(h_bottom < h_top)) fail_input("ground truth: the rays' heights must satisfy bottom < top, got ", h_bottom, " and ", h_top);
  const Direction d{from_rpc, to_rpc, grid, geometry::UtmProjection(grid.zone), h_bottom, h_top,
                    from_reference ? 1.0 : -1.0, from_width, from_height};
  const RasterInfo to_info = to_invmap.info();
  std::vector<InputPort> inputs{{.name = "map", .bands = 2, .halo = 0, .in_plan = true},
                                 {.name = "lidar", .edge = EdgePolicy::Nodata, .window = Window::Planned},
                                 {.name = "invmap", .bands = 2, .edge = EdgePolicy::Nodata, .window = Window::Planned}};
  std::vector<OutputPort> outputs{{.name = "disparity"}, {.name = "dy"}};
  std::vector<const RasterSource*> sources{&from_map, &lidar, &to_invmap};
  std::vector<RasterSink*> sinks{&disparity, &dy};
  if (mask) {
    inputs.push_back({.name = "buildings", .type = PixelType::U8, .edge = EdgePolicy::Constant, .window = Window::Planned});
    outputs.push_back({.name = "mask", .type = PixelType::U8});
    sources.push_back(building_mask);
    sinks.push_back(mask);
  }
  const Kernel<TruthDirectionSummary, NoState, TruthPlan> kernel{
      .spec = {.name = from_reference ? "truth_ref" : "truth_sec",
               .inputs = inputs,
               .outputs = outputs,
               // The lattice (8 doubles a node, a node per 64 pixels) and the LiDAR's block maxima.
               .tile_bytes = 1LL << 20,
               .min_tile = 32},
      .plan = [&d, to_info](const PlanContext& p) { return plan_tile(d, p.in.get<float>(0, 0), p.in.get<float>(0, 1), to_info); },
      .run = [&d](const auto& ctx, const TileInputs& in, const TileOutputs& out) { return run_tile(d, ctx.plan, in, out); }};
  return stream(kernel, sources, sinks, stream_options).summary;
}

std::pair<LrrlSummary, LrrlSummary> lrrl_check(const RasterSource& raw_ref, const RasterSource& raw_sec,
                                               double threshold_px, double max_abs_disparity, RasterSink& kept_ref,
                                               RasterSink& code_ref, RasterSink& kept_sec, RasterSink& code_sec,
                                               const StreamOptions& stream_options) {
  const i64 reach = static_cast<i64>(std::ceil(std::max(0.0, max_abs_disparity))) + 2;
  const Kernel<LrrlPair> kernel{
      .spec = {.name = "truth_lrrl",
               .inputs = {{.name = "raw_ref", .edge = EdgePolicy::Nodata, .window = Window::Planned},
                          {.name = "raw_sec", .edge = EdgePolicy::Nodata, .window = Window::Planned}},
               .outputs = {{.name = "kept_ref"}, {.name = "code_ref", .type = PixelType::U8},
                           {.name = "kept_sec"}, {.name = "code_sec", .type = PixelType::U8}}},
      .plan = [reach](const PlanContext& p) {
        const Rect& c = p.tile.core;
        const Rect w{c.x - reach, c.y, c.width + 2 * reach, c.height};
        return TilePlan{.windows = {w, w}};
      },
      .run = [threshold_px](const auto& ctx, const TileInputs& in, const TileOutputs& out) {
        const Rect& c = ctx.tile.core;
        const View<const float> ref = in.get<float>(0), sec = in.get<float>(1);
        LrrlPair s;
        check_direction(ref.sub(c), sec, 1.0, threshold_px, out.get<float>(0), out.get<std::uint8_t>(1), s.ref);
        check_direction(sec.sub(c), ref, -1.0, threshold_px, out.get<float>(2), out.get<std::uint8_t>(3), s.sec);
        return s;
      }};
  const LrrlPair r =
      stream(kernel, {&raw_ref, &raw_sec}, {&kept_ref, &code_ref, &kept_sec, &code_sec}, stream_options).summary;
  return {r.ref, r.sec};
}

double GroundTruthSummary::rays_per_second() const {
  return rays_seconds > 0 ? static_cast<double>(ref.pixels + sec.pixels) / rays_seconds : 0.0;
}

nlohmann::json GroundTruthSummary::to_json() const {
  return {{"format", "tessera-ground-truth"},
          {"version", 1},
          {"reference", direction_json(ref, lrrl_ref)},
          {"secondary", direction_json(sec, lrrl_sec)},
          {"lidar_cells_filled", lidar_cells_filled},
          {"ray_heights_m", {h_bottom, h_top}},
          {"seconds", seconds},
          {"rays_seconds", rays_seconds},
          {"gaps_seconds", gaps_seconds},
          {"lrrl_seconds", lrrl_seconds},
          {"export_seconds", export_seconds},
          {"rays_per_second", rays_per_second()},
          {"exact_check", {{"rays", exact_check.rays},
                           {"both", exact_check.both},
                           {"only_fast", exact_check.only_fast},
                           {"only_exact", exact_check.only_exact},
                           {"max_abs_difference_px", exact_check.max_abs_difference_px},
                           {"mean_abs_difference_px", exact_check.mean_abs_difference_px},
                           {"exact_rays_per_second", exact_check.exact_rays_per_second}}},
          {"lrrl_codes", {{"no_truth", int(kLrrlNoTruth)}, {"removed", int(kLrrlRemoved)}, {"kept", int(kLrrlKept)}}},
          {"convention",
           "D = x_sec - x_ref in the rectified frame in both disp_ref.tif (at reference pixels) and disp_sec.tif (at "
           "secondary pixels); dy = y_sec - y_ref; pixel centres at integers; NaN: no truth"}};
}

std::string GroundTruthSummary::brief() const {
  char buf[400];
  std::snprintf(buf, sizeof buf,
                "ground truth: reference %lld of %lld pixels (LRRL removed %.2f%%), secondary %lld of %lld (%.2f%%); "
                "disparity [%.2f, %.2f] px, mean |dy| %.3f px; %.2f M rays/s, %.1f s",
                static_cast<long long>(lrrl_ref.kept), static_cast<long long>(ref.pixels),
                100.0 * lrrl_ref.removed_fraction(), static_cast<long long>(lrrl_sec.kept),
                static_cast<long long>(sec.pixels), 100.0 * lrrl_sec.removed_fraction(), ref.disparity_min,
                ref.disparity_max, ref.truths ? ref.sum_abs_dy / static_cast<double>(ref.truths) : 0.0,
                rays_per_second() / 1e6, seconds);
  return buf;
}

namespace truth_files {

GroundTruthSummary ground_truth_on(const RectifiedPair& pair, const PairMaps& maps, const BridgedLidar& bridged,
                                   const fs::path& out_dir, const GroundTruthOptions& options,
                                   const RectViewMasks* masks) {
  const auto& ref_map = maps.ref_map;
  const auto& sec_map = maps.sec_map;
  const auto& ref_inv = maps.ref_inv;
  const auto& sec_inv = maps.sec_inv;
  GroundTruthSummary s;
  const geometry::DsmGrid& grid = bridged.grid;
  const auto& filled = bridged.filled;
  s.lidar_cells_filled = bridged.gaps.filled;
  s.h_top = bridged.h_top;
  s.h_bottom = bridged.h_bottom;

  const Stopwatch rays;
  auto frame = [&](const char* tag, PixelType type) { return frame_chip(out_dir, tag, pair, type); };
  const auto raw_ref = frame("raw_ref", PixelType::F32), dy_ref = frame("dy_ref", PixelType::F32);
  const auto raw_sec = frame("raw_sec", PixelType::F32), dy_sec = frame("dy_sec", PixelType::F32);
  const RasterSource* buildings = masks ? masks->buildings : nullptr;
  s.ref = truth_disparity(*ref_map, pair.reference.rpc, pair.reference.width, pair.reference.height, *filled, grid,
                          pair.secondary.rpc, *sec_inv, true, s.h_bottom, s.h_top, *raw_ref, *dy_ref, options.stream,
                          buildings, masks ? masks->ref : nullptr);
  s.sec = truth_disparity(*sec_map, pair.secondary.rpc, pair.secondary.width, pair.secondary.height, *filled, grid,
                          pair.reference.rpc, *ref_inv, false, s.h_bottom, s.h_top, *raw_sec, *dy_sec, options.stream,
                          buildings, masks ? masks->sec : nullptr);
  s.rays_seconds = rays.seconds();
  if (options.exact_check_rays > 0)
    s.exact_check = check_against_exact(pair, *ref_map, *sec_inv, *filled, grid, *raw_ref, s.h_bottom, s.h_top,
                                        options.exact_check_rays);

  const Stopwatch lrrl_time;
  const auto kept_ref = frame("disp_ref", PixelType::F32), code_ref = frame("lrrl_ref", PixelType::U8);
  const auto kept_sec = frame("disp_sec", PixelType::F32), code_sec = frame("lrrl_sec", PixelType::U8);
  const double reach = std::max({std::abs(s.ref.disparity_min), std::abs(s.ref.disparity_max),
                                 std::abs(s.sec.disparity_min), std::abs(s.sec.disparity_max)});
  std::tie(s.lrrl_ref, s.lrrl_sec) = lrrl_check(*raw_ref, *raw_sec, options.lrrl_threshold_px, reach, *kept_ref,
                                                *code_ref, *kept_sec, *code_sec, options.stream);

  s.lrrl_seconds = lrrl_time.seconds();
  const Stopwatch export_time;
  const int threads = options.stream.resolved_threads();
  const std::string d_convention = "D = x_sec - x_ref (rectified frame, pixel centres at integers), after the LRRL check; NaN: none";
  export_frame(*kept_ref, out_dir / "disp_ref.tif", d_convention + "; at reference pixels", true, threads);
  export_frame(*kept_sec, out_dir / "disp_sec.tif", d_convention + "; at secondary pixels", true, threads);
  export_frame(*dy_ref, out_dir / "dy_ref.tif", "y_sec - y_ref at reference pixels (px); NaN: none", true, threads);
  export_frame(*dy_sec, out_dir / "dy_sec.tif", "y_sec - y_ref at secondary pixels (px); NaN: none", true, threads);
  const std::string codes = "LRRL: 0 no truth, 1 removed, 2 kept";
  export_frame(*code_ref, out_dir / "lrrl_ref.tif", codes, false, threads);
  export_frame(*code_sec, out_dir / "lrrl_sec.tif", codes, false, threads);
  s.export_seconds = export_time.seconds();
  return s;
}

}  // namespace truth_files

GroundTruthSummary write_ground_truth(const RectifiedPair& pair, const fs::path& lidar, const fs::path& out_dir,
                                      const GroundTruthOptions& options) {
  const Stopwatch timer;
  options.validate();
  if (out_dir.empty()) fail_input("ground truth: the output folder is empty: name one");
  const truth_files::PairMaps maps = truth_files::open_maps(pair);
  fs::create_directories(out_dir);
  const Stopwatch gaps_time;
  const truth_files::BridgedLidar bridged =
      truth_files::bridge_lidar(lidar, out_dir, "truth", options.gaps, options.height_margin_m, options.stream, "ground truth");
  const double gaps_seconds = gaps_time.seconds();
  GroundTruthSummary s = truth_files::ground_truth_on(pair, maps, bridged, out_dir, options, nullptr);
  s.gaps_seconds = gaps_seconds;
  s.seconds = timer.seconds();
  write_file_atomically(out_dir / "truth.json", s.to_json().dump(2) + "\n");
  return s;
}

}  // namespace tessera::stereo
