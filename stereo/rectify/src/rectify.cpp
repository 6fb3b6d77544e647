#include "tessera/stereo/rectify.hpp"
#include "tessera/stereo/rectified_pair.hpp"

#include <Eigen/Cholesky>
#include <Eigen/LU>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <fstream>
#include <limits>
#include <mutex>
#include <sstream>

#include "tessera/core/atomic_file.hpp"
#include "tessera/core/chip_file.hpp"
#include "tessera/core/reduce.hpp"
#include "tessera/core/timer.hpp"
#include "tessera/geometry/affine.hpp"
#include "tessera/raster/crs.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "tessera/raster/quicklook.hpp"
#include "vertical_consistency.hpp"

namespace tessera::stereo {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using Eigen::Matrix3d;
using Eigen::Vector2d;
using geometry::Match;

namespace {

double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

Matrix3d translation(double dx, double dy) {
  Matrix3d T = Matrix3d::Identity();
  T(0, 2) = dx;
  T(1, 2) = dy;
  return T;
}

Vector2d apply(const Matrix3d& H, const Vector2d& p) { return geometry::apply_homography(H, p); }

// Corners of a rect as pixel centres (the outermost pixels).
std::vector<Vector2d> corners(const Rect& r) {
  const double x0 = double(r.x), y0 = double(r.y), x1 = double(r.right() - 1), y1 = double(r.bottom() - 1);
  return {{x0, y0}, {x1, y0}, {x0, y1}, {x1, y1}};
}

// Smallest pixel rect holding the points (pixel centres), grown by margin.
Rect bounding_rect(const std::vector<Vector2d>& pts, double margin = 0) {
  double x0 = std::numeric_limits<double>::infinity(), y0 = x0, x1 = -x0, y1 = -x0;
  for (const auto& p : pts) {
    x0 = std::min(x0, p.x());
    y0 = std::min(y0, p.y());
    x1 = std::max(x1, p.x());
    y1 = std::max(y1, p.y());
  }
  if (!std::isfinite(x0) || !std::isfinite(x1) || !std::isfinite(y0) || !std::isfinite(y1)) return Rect{};
  const i64 ix0 = static_cast<i64>(std::floor(x0 - margin)), iy0 = static_cast<i64>(std::floor(y0 - margin));
  const i64 ix1 = static_cast<i64>(std::ceil(x1 + margin)), iy1 = static_cast<i64>(std::ceil(y1 + margin));
  return Rect{ix0, iy0, ix1 - ix0 + 1, iy1 - iy0 + 1};
}

// World point seen at reference pixel p at height h.
bool localize_at(const geometry::RpcModel& rpc, const Vector2d& p, double h, double& lon, double& lat) {
  const geometry::Localization loc = geometry::localize(rpc, p.x(), p.y(), h);
  lon = loc.lon;
  lat = loc.lat;
  return loc.ok();
}

// The secondary pixel of reference pixel p at height h (NaN if localization fails).
Vector2d transfer(const StereoImage& ref, const StereoImage& sec, const Vector2d& p, double h) {
  double lon, lat;
  if (!localize_at(ref.rpc, p, h, lon, lat)) return Vector2d(NAN, NAN);
  return sec.rpc.project(lon, lat, h);
}

raster::Homography to_row_major(const Matrix3d& H) {
  raster::Homography out{};
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) out[static_cast<std::size_t>(r * 3 + c)] = H(r, c);
  return out;
}

nlohmann::json matrix_json(const Matrix3d& M) {
  nlohmann::json rows = nlohmann::json::array();
  for (int r = 0; r < 3; ++r) rows.push_back({M(r, 0), M(r, 1), M(r, 2)});
  return rows;
}

nlohmann::json rect_json(const Rect& r) { return {{"x", r.x}, {"y", r.y}, {"width", r.width}, {"height", r.height}}; }

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  const std::size_t k = std::min(v.size() - 1, static_cast<std::size_t>(std::floor(q * double(v.size() - 1) + 0.5)));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

// Statistics of signed row differences y_ref - y_sec.
struct RowStats {
  i64 count = 0;
  double mean_abs = 0, median_abs = 0, p95_abs = 0, max_abs = 0, mean_signed = 0;
};
RowStats row_stats(const std::vector<double>& signed_dy) {
  RowStats r;
  r.count = static_cast<i64>(signed_dy.size());
  if (signed_dy.empty()) return r;
  std::vector<double> a;
  a.reserve(signed_dy.size());
  for (double d : signed_dy) {
    a.push_back(std::abs(d));
    r.mean_abs += std::abs(d);
    r.mean_signed += d;
  }
  r.mean_abs /= double(a.size());
  r.mean_signed /= double(a.size());
  r.median_abs = quantile(a, 0.5);
  r.p95_abs = quantile(a, 0.95);
  r.max_abs = *std::max_element(a.begin(), a.end());
  return r;
}

void write_json_atomically(const nlohmann::json& j, const fs::path& path) {
  write_file_atomically(path, j.dump(2) + "\n");
}

struct TileHeights {
  double lo, hi;
  double mid() const { return 0.5 * (lo + hi); }
};

// The DEM's heights under the reference chip, per cell of a fixed grid (so
// that they do not depend on the rectification's tiles, whose size the
// engine may change to fit the budget): for each cell, the DEM cells any of
// its pixels' rays can meet between the DEM's lowest and highest heights
// (its corners localized at both, taken into the DEM's grid), and the valid
// heights there.
class HeightCells {
 public:
  static constexpr i64 kCell = 100;  // reference pixels

  struct Cell {
    Rect core;  // reference pixels
    TileHeights heights{0, 0};
    bool known = false;  // valid DEM heights under it
  };
  struct List {
    std::vector<Cell> cells;  // in grid order
    void operator+=(const List& o) { cells.insert(cells.end(), o.cells.begin(), o.cells.end()); }
  };

  explicit HeightCells(std::vector<Cell> cells, TileHeights whole) : cells_(std::move(cells)), whole_(whole) {}

  // The heights under a reference rect: the union of the known cells it
  // meets, or the whole DEM's range when it meets none.
  TileHeights over(const Rect& r) const {
    TileHeights h{std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity()};
    for (const Cell& c : cells_)
      if (c.known && !c.core.intersect(r).empty()) h = TileHeights{std::min(h.lo, c.heights.lo), std::max(h.hi, c.heights.hi)};
    return std::isfinite(h.lo) ? h : whole_;
  }

 private:
  std::vector<Cell> cells_;
  TileHeights whole_;
};

// Where reference pixels' rays meet the DEM's grid (raster::CrsTransform
// from WGS84, then the DEM's geotransform).
class DemLocator {
 public:
  DemLocator(const raster::GdalSource& dem, const fs::path& path, TileHeights range)
      : range_(range), extent_(dem.info().extent()) {
    const auto gt = dem.geotransform();
    if (!gt) fail_input(path.string(), ": the DEM has no geotransform");
    gt_ = *gt;
    det_ = gt_[1] * gt_[5] - gt_[2] * gt_[4];
    if (det_ == 0) fail_input(path.string(), ": the DEM's geotransform is singular");
    if (dem.srs_wkt().empty()) fail_input(path.string(), ": the DEM has no spatial reference");
    to_dem_ = std::make_unique<raster::CrsTransform>(dem.srs_wkt(), path.string());
  }

  // The DEM cells the rays of a reference rect's pixels can meet: its
  // corners localized at the DEM's lowest and highest heights, plus two
  // cells for the interpolation between DEM posts (empty when it misses the
  // DEM).
  Rect window(const geometry::RpcModel& rpc, const Rect& r) const {
    std::vector<Vector2d> cells;
    for (const auto& c : corners(r))
      for (double h : {range_.lo, range_.hi}) {
        double lon, lat;
        if (!localize_at(rpc, c, h, lon, lat)) continue;
        double x = lon, y = lat;
        {
          // One transformation object for all tiles: not thread-safe.
          std::lock_guard lock(mutex_);
          if (!to_dem_->from_wgs84(x, y)) continue;
        }
        // Inverse geotransform (GDAL corner convention), to our pixel centres.
        const double u = x - gt_[0], v = y - gt_[3];
        const double col = (gt_[5] * u - gt_[2] * v) / det_ - 0.5;
        const double row = (-gt_[4] * u + gt_[1] * v) / det_ - 0.5;
        cells.push_back(Vector2d(col, row));
      }
    return bounding_rect(cells, 2).intersect(extent_);
  }

 private:
  TileHeights range_;
  Rect extent_;
  std::array<double, 6> gt_{};
  double det_ = 0;
  std::unique_ptr<raster::CrsTransform> to_dem_;
  mutable std::mutex mutex_;
};

// The DEM's heights under the reference, a streamed job over cells of the
// reference: each cell's plan finds its DEM window, the kernel reduces it;
// options.dem_margin_m is added on both sides.
HeightCells height_cells_from_dem(const StereoImage& ref, const RectifyOptions& options) {
  auto dem = raster::GdalSource::open(options.dem);
  const ValueRange whole = raster_range(*dem, 0, options.stream);
  if (whole.empty()) fail_input(options.dem.string(), ": the DEM has no valid height");
  const auto locator = std::make_shared<const DemLocator>(*dem, options.dem, TileHeights{whole.min, whole.max});
  const geometry::RpcModel rpc = ref.rpc;
  const double margin = options.dem_margin_m;
  const Kernel<HeightCells::List> kernel{
      .spec = {.name = "dem-heights", .inputs = {{.name = "dem", .edge = EdgePolicy::Nodata, .window = Window::Planned}}},
      .plan = [locator, rpc](const PlanContext& p) { return TilePlan{.windows = {locator->window(rpc, p.tile.core)}}; },
      .run =
          [margin](const auto& ctx, const TileInputs& in, const TileOutputs&) {
            const ValueRange r = value_range(in.get<float>(0));
            HeightCells::Cell c{ctx.tile.core, TileHeights{r.min - margin, r.max + margin}, !r.empty()};
            return HeightCells::List{{c}};
          }};
  StreamOptions so = options.stream;
  so.tile_width = so.tile_height = HeightCells::kCell;
  so.extent = ref.pixels->info().extent();
  return HeightCells(stream(kernel, {dem.get()}, {}, so).summary.cells,
                     TileHeights{whole.min - margin, whole.max + margin});
}

}  // namespace

void RectifyOptions::validate() const {
  if (tile < 64) fail_input("rectify option tile = ", tile, ": must be >= 64 pixels");
  if (overlap < 0 || overlap >= tile) fail_input("rectify option overlap = ", overlap, ": must be in [0, tile = ", tile, ")");
  if (!dem.empty() && !(dem_margin_m >= 0)) fail_input("rectify option dem_margin_m = ", dem_margin_m, ": must be >= 0");
  if (!(height_min < height_max) || !std::isfinite(height_min) || !std::isfinite(height_max))
    fail_input("rectify options height_min, height_max = [", height_min, ", ", height_max,
               "]: the height range must be finite with min < max");
  if (min_matches < 3) fail_input("rectify option min_matches = ", min_matches, ": must be >= 3");
  if (!(max_v_departure_px > 0))
    fail_input("rectify option max_v_departure_px = ", max_v_departure_px, ": must be > 0");
  if (!(sift_prior_px > 0)) fail_input("rectify option sift_prior_px = ", sift_prior_px, ": must be > 0");
  sift.validate();
  stream.validate();
}

std::pair<double, double> dem_height_range(const fs::path& path, const StreamOptions& stream_options) {
  auto dem = raster::GdalSource::open(path);
  const ValueRange r = raster_range(*dem, 0, stream_options);
  if (r.empty()) fail_input(path.string(), ": the DEM has no valid height");
  return {r.min, r.max};
}

namespace {

// The chip-centre rectification G1, G2: it fixes the common rectified frame
// that every tile is placed in (disparity 0 at the chip centre, mid height).
struct CommonFrame {
  Matrix3d G1, G2;
  double h_mid = 0;
};

CommonFrame chip_frame(const StereoImage& ref, const StereoImage& sec, const RectifyOptions& options) {
  const RasterInfo ri = ref.pixels->info();
  CommonFrame f;
  f.h_mid = 0.5 * (options.height_min + options.height_max);
  const Vector2d chip_centre(0.5 * double(ri.width - 1), 0.5 * double(ri.height - 1));
  double lon0, lat0;
  if (!localize_at(ref.rpc, chip_centre, f.h_mid, lon0, lat0))
    fail_input("rectify: cannot localize the centre of ", ref.name, " at height ", f.h_mid, " m with its RPC");
  const geometry::LocalFrame frame0(lon0, lat0, f.h_mid);
  const auto A1g = geometry::affine_approximation(ref.rpc, lon0, lat0, f.h_mid, frame0);
  const auto A2g = geometry::affine_approximation(sec.rpc, lon0, lat0, f.h_mid, frame0);
  const geometry::RectifyingSimilarities G =
      geometry::rectifying_similarities(geometry::affine_fundamental_matrix(A1g, A2g));
  f.G1 = G.S1;
  const Vector2d q0 = sec.rpc.project(lon0, lat0, f.h_mid);
  f.G2 = translation(apply(f.G1, chip_centre).x() - apply(G.S2, q0).x(), 0) * G.S2;
  return f;
}

// Per-tile result of the streamed pass (affine geometry and SIFT matches).
struct TileGeometry {
  Tile tile;
  TileHeights heights{0, 0};
  Rect secondary_window;
  Matrix3d S1 = Matrix3d::Identity(), S2 = Matrix3d::Identity();
  Vector2d centre, centre_secondary;
  double affine_error_px = 0;
  std::vector<Match> matches;
  i64 rejected = 0;     // matches no height in the range explains
  std::string problem;  // why the tile's own geometry is unusable
};

// A tile's plan: the window of the secondary it is matched with (read
// only when keypoints are detected per tile).
struct RectTilePlan : TilePlan {
  Rect secondary_window;
};

struct TileGeometries {
  std::vector<TileGeometry> tiles;  // in tile order
  void operator+=(const TileGeometries& o) { tiles.insert(tiles.end(), o.tiles.begin(), o.tiles.end()); }
};

// Keeps the matches a world point inside the tile's height range can
// explain: p2 must lie on the segment that p1 traces in the secondary
// between the heights, give or take the prior's margin (RPC biases).
// Repetitive texture (parking lots, roof patterns) otherwise yields
// consistent-looking wrong matches that widen the disparity range and tilt
// the vertical alignment.
void keep_explained_matches(const StereoImage& ref, const StereoImage& sec, const std::vector<Match>& matches,
                            const TileHeights& th, double prior_px, TileGeometry& g) {
  for (const Match& mm : matches) {
    const Vector2d lo = transfer(ref, sec, mm.p1, th.lo);
    const Vector2d hi = transfer(ref, sec, mm.p1, th.hi);
    const Vector2d seg = hi - lo;
    const double len2 = seg.squaredNorm();
    if (!lo.allFinite() || !hi.allFinite() || !(len2 > 0)) continue;
    const double t = (mm.p2 - lo).dot(seg) / len2;
    const double margin = prior_px / std::sqrt(len2);
    if (t >= -margin && t <= 1 + margin) g.matches.push_back(mm);
    else ++g.rejected;
  }
}

// The streamed pass over the reference tiles: per tile, the affine
// approximation, F, the similarities and the SIFT matches with the
// secondary window the RPCs predict over the tile's heights. The engine
// reads the reference tile (core + overlap, NaN outside) and the secondary
// window inside the budget.
std::vector<TileGeometry> tile_geometries(const StereoImage& ref, const StereoImage& sec,
                                          const RectifyOptions& options, double h_mid,
                                          std::shared_ptr<const HeightCells> dem_heights, StreamSummary& run) {
  const Rect sec_extent = sec.pixels->info().extent();
  const TileHeights scene{options.height_min, options.height_max};
  auto heights_of = [dem_heights, scene](const Tile& t) { return dem_heights ? dem_heights->over(t.read) : scene; };
  // With both images' keypoint grids the tile matches keypoints already
  // detected (no pixels are read); without, it detects them in the
  // reference tile (core + overlap) and the secondary window.
  const bool shared = ref.keypoints != nullptr && sec.keypoints != nullptr;
  const Kernel<TileGeometries, NoState, RectTilePlan> kernel{
      // Smaller tiles rectify as well (a finer piecewise approximation),
      // so the engine may shrink them to fit the budget, down to twice the
      // overlap.
      .spec = {.name = "tile_rectification",
               .halo = options.overlap,
               .inputs = {{.name = "reference", .edge = EdgePolicy::Nodata, .window = Window::Planned},
                          {.name = "secondary", .edge = EdgePolicy::Nodata, .window = Window::Planned}},
               .min_tile = std::max<i64>(64, 2 * options.overlap)},
      .plan =
          [&ref, &sec, options, heights_of, sec_extent, shared](const PlanContext& p) {
            // Where the tile is searched for in the secondary: its read rect
            // through the RPCs at both ends of its heights, plus the prior's margin.
            std::vector<Vector2d> pts;
            const TileHeights th = heights_of(p.tile);
            for (const auto& c : corners(p.tile.read))
              for (double h : {th.lo, th.hi}) {
                const Vector2d q = transfer(ref, sec, c, h);
                if (q.allFinite()) pts.push_back(q);
              }
            const Rect w = bounding_rect(pts, options.sift_prior_px + 8).intersect(sec_extent);
            const Rect padded = p.tile.core.expanded(options.overlap);
            RectTilePlan plan;
            plan.secondary_window = w;
            plan.windows = {shared ? Rect{} : padded, shared ? Rect{} : w};
            plan.tile_bytes = w.empty()  ? 0
                              : shared ? geometry::keypoint_match_bytes(options.sift)
                                       : geometry::sift_match_bytes(padded, w, options.sift);
            return plan;
          },
      .run =
          [&ref, &sec, options, heights_of, h_mid, shared](const auto& ctx, const TileInputs& in, const TileOutputs&) {
            const Tile& t = ctx.tile;
            TileGeometry g;
            g.tile = t;
            g.heights = heights_of(t);
            g.secondary_window = ctx.plan.secondary_window;
            const double h_tile = g.heights.mid();
            g.centre = Vector2d(0.5 * double(t.core.x + t.core.right() - 1), 0.5 * double(t.core.y + t.core.bottom() - 1));
            double lon, lat;
            if (!localize_at(ref.rpc, g.centre, h_mid, lon, lat)) {
              g.problem = "the RPC cannot localize the tile centre";
              return TileGeometries{{std::move(g)}};
            }
            g.centre_secondary = sec.rpc.project(lon, lat, h_mid);
            // The affine cameras are expanded at the tile's own height.
            double lon_t = lon, lat_t = lat;
            if (h_tile != h_mid && !localize_at(ref.rpc, g.centre, h_tile, lon_t, lat_t)) {
              g.problem = "the RPC cannot localize the tile centre";
              return TileGeometries{{std::move(g)}};
            }
            const geometry::LocalFrame frame(lon_t, lat_t, h_tile);
            const auto A1 = geometry::affine_approximation(ref.rpc, lon_t, lat_t, h_tile, frame);
            const auto A2 = geometry::affine_approximation(sec.rpc, lon_t, lat_t, h_tile, frame);
            const Matrix3d F = geometry::affine_fundamental_matrix(A1, A2);
            const geometry::RectifyingSimilarities S = geometry::rectifying_similarities(F);
            g.S1 = S.S1;
            g.S2 = S.S2;
            g.affine_error_px = geometry::affine_approximation_error(ref.rpc, A1, t.read, g.heights.lo, g.heights.hi).max_px;
            if (g.secondary_window.empty()) {
              g.problem = "the tile's secondary window lies outside the secondary image";
              return TileGeometries{{std::move(g)}};
            }
            geometry::SiftMatchOptions so = options.sift;
            so.prior_F = F;
            so.prior_threshold_px = options.sift_prior_px;
            const int cap = options.sift.sift.max_keypoints;
            const auto m = shared ? geometry::match_keypoint_sets(ref.keypoints->inside(t.core.expanded(options.overlap), cap),
                                                                  sec.keypoints->inside(g.secondary_window, cap), so)
                                  : geometry::match_sift(in.get<float>(0), in.get<float>(1), so);
            keep_explained_matches(ref, sec, m.matches, g.heights, options.sift_prior_px, g);
            return TileGeometries{{std::move(g)}};
          }};
  StreamOptions so = options.stream;
  so.tile_width = so.tile_height = options.tile;
  so.extent = ref.pixels->info().extent();
  auto result = stream(kernel, {ref.pixels, sec.pixels}, {}, so);
  run = result.stream;
  std::vector<TileGeometry> out = std::move(result.summary.tiles);
  for (std::size_t k = 0; k < out.size(); ++k)
    TESSERA_ASSERT(out[k].tile.id == static_cast<i64>(k), "tile geometry ", k, " holds tile ", out[k].tile.id);
  return out;
}

// The matches a tile's vertical alignment and range use: its own, or, with
// fewer than options.min_matches, its 8 neighbours' as well; none when even
// those are too few (the tile then falls back to the RPC-only rectification).
std::vector<Match> matches_to_use(const std::vector<TileGeometry>& geo, std::size_t id, const RectifyOptions& options,
                                  TileRectification& tr) {
  const TileGeometry& g = geo[id];
  i64 cols = 0;
  for (const auto& t : geo) cols = std::max(cols, t.tile.col + 1);
  const i64 rows = static_cast<i64>(geo.size()) / cols;
  std::vector<Match> used = g.matches;
  if (static_cast<int>(used.size()) < options.min_matches) {
    for (i64 dr = -1; dr <= 1; ++dr)
      for (i64 dc = -1; dc <= 1; ++dc) {
        const i64 c = g.tile.col + dc, r = g.tile.row + dr;
        if ((dr == 0 && dc == 0) || c < 0 || r < 0 || c >= cols || r >= rows) continue;
        const auto& nm = geo[static_cast<std::size_t>(r * cols + c)].matches;
        used.insert(used.end(), nm.begin(), nm.end());
      }
    tr.borrowed = static_cast<int>(used.size()) >= options.min_matches;
  }
  if (static_cast<int>(used.size()) < options.min_matches) {
    tr.fallback = true;
    tr.fallback_reason = g.problem.empty() ? "too few SIFT matches (" + std::to_string(used.size()) +
                                                 " with the neighbours', need " + std::to_string(options.min_matches) +
                                                 ")"
                                           : g.problem;
    tr.borrowed = false;
    used.clear();
  }
  return used;
}

// Fits the tile's vertical correction V from its matches (RPC-only tiles
// keep the identity).
void fit_vertical_correction(const TileGeometry& g, const std::vector<Match>& used, TileRectification& tr) {
  if (tr.fallback) return;
  std::vector<Match> rectified;
  rectified.reserve(used.size());
  for (const auto& m : used) rectified.push_back(Match{apply(tr.S1, m.p1), apply(tr.S2, m.p2)});
  geometry::VerticalAlignmentOptions vo;
  vo.span_px = double(g.tile.read.width);
  const auto va = geometry::refine_vertical_alignment(rectified, vo);
  tr.shear_dropped = va.shear_dropped;
  tr.V = geometry::vertical_correction(va);
  tr.row_rms_before_px = va.rms_before_px;
  tr.row_rms_after_px = va.rms_after_px;
  tr.matches_used = static_cast<i64>(used.size());
}

// Replaces the V of every tile that departs from its neighbours'
// (vertical_consistency.hpp), probing each tile at the secondary pixels of
// its core's corners at mid height.
void replace_departing_corrections(const StereoImage& ref, const StereoImage& sec, double h_mid,
                                   const RectifyOptions& options, const std::vector<TileGeometry>& geo,
                                   const std::vector<std::vector<Match>>& used, std::vector<TileRectification>& tiles) {
  std::vector<detail::TileRowCorrection> corrections(tiles.size());
  for (std::size_t k = 0; k < tiles.size(); ++k) {
    const TileRectification& tr = tiles[k];
    auto& c = corrections[k];
    c.col = geo[k].tile.col;
    c.row = geo[k].tile.row;
    c.fitted = !tr.fallback;
    c.S2 = tr.S2;
    c.V = tr.V;
    for (const auto& p : corners(tr.core)) c.probes.push_back(transfer(ref, sec, p, h_mid));
  }
  for (const auto& d : detail::find_vertical_departures(corrections, options.max_v_departure_px)) {
    TileRectification& tr = tiles[d.tile];
    tr.v_departed = true;
    tr.v_departure_px = d.departure_px;
    tr.V = translation(0, d.translation_px);
    double sum = 0;
    for (const auto& m : used[d.tile]) {
      const double dy = apply(tr.S1, m.p1).y() - apply(tr.V * tr.S2, m.p2).y();
      sum += dy * dy;
    }
    tr.row_rms_after_px = used[d.tile].empty() ? 0 : std::sqrt(sum / double(used[d.tile].size()));
  }
}

// Places the tile in the common frame: its centre where G1 puts it, rows
// shared between the views, the centre's mid-height disparity as G1/G2 give
// it.
void place_tile(const CommonFrame& f, const TileGeometry& g, TileRectification& tr) {
  const Vector2d a = apply(f.G1, g.centre) - apply(tr.S1, g.centre);
  const double a2x = apply(f.G2, g.centre_secondary).x() - apply(tr.V * tr.S2, g.centre_secondary).x();
  tr.H1 = translation(a.x(), a.y()) * tr.S1;
  tr.H2 = translation(a2x, a.y()) * tr.V * tr.S2;
}

// One horizontal affine correction of every secondary homography,
// x2 <- x2 - (alpha x2 + beta y2 + gamma), fitted so that the mid-height
// plane has disparity ~0 all over the chip: without it the similarities
// leave a horizontal scale/shear between the views, a disparity gradient on
// flat ground that widens every tile's disparity range. Rows are untouched,
// so the rectification itself does not change.
void flatten_mid_height_disparity(const StereoImage& ref, const StereoImage& sec, double h_mid,
                                  std::vector<TileRectification>& tiles) {
  Eigen::Matrix3d AtA = Eigen::Matrix3d::Zero();
  Eigen::Vector3d Atb = Eigen::Vector3d::Zero();
  for (const auto& tr : tiles) {
    for (const auto& c : corners(tr.core)) {
      const Vector2d q = transfer(ref, sec, c, h_mid);
      if (!q.allFinite()) continue;
      const Vector2d r2 = apply(tr.H2, q);
      const double d = r2.x() - apply(tr.H1, c).x();
      const Eigen::Vector3d a(r2.x(), r2.y(), 1.0);
      AtA += a * a.transpose();
      Atb += a * d;
    }
  }
  const Eigen::Vector3d abc = AtA.ldlt().solve(Atb);
  if (!abc.allFinite()) return;
  Matrix3d C = Matrix3d::Identity();
  C(0, 0) = 1.0 - abc[0];
  C(0, 1) = -abc[1];
  C(0, 2) = -abc[2];
  for (auto& tr : tiles) tr.H2 = C * tr.H2;
}

// The tile's disparity range: the RPCs' over its heights (plus the prior's
// margin for RPC biases) bounds what its matches give.
void tile_disparity_range(const StereoImage& ref, const StereoImage& sec, const RectifyOptions& options,
                          const TileGeometry& g, const std::vector<Match>& used, TileRectification& tr) {
  const geometry::DisparityRangeOptions dro;
  double rpc_min = std::numeric_limits<double>::infinity(), rpc_max = -rpc_min;
  const TileHeights& th = g.heights;
  for (const auto& c : corners(g.tile.read))
    for (double h : {th.lo, th.mid(), th.hi}) {
      const Vector2d q = transfer(ref, sec, c, h);
      if (!q.allFinite()) continue;
      const double d = apply(tr.H2, q).x() - apply(tr.H1, c).x();
      rpc_min = std::min(rpc_min, d);
      rpc_max = std::max(rpc_max, d);
    }
  if (!std::isfinite(rpc_min)) rpc_min = rpc_max = 0;
  const double rpc_margin = dro.margin_px + dro.margin_fraction * (rpc_max - rpc_min);
  rpc_min -= rpc_margin + options.sift_prior_px;
  rpc_max += rpc_margin + options.sift_prior_px;
  tr.disparity_min = tr.rpc_disparity_min = rpc_min;
  tr.disparity_max = tr.rpc_disparity_max = rpc_max;
  if (tr.fallback) return;
  std::vector<Match> placed;
  placed.reserve(used.size());
  for (const auto& m : used) placed.push_back(Match{apply(tr.H1, m.p1), apply(tr.H2, m.p2)});
  const auto range = geometry::disparity_range(placed, dro);
  if (range.max > rpc_min && range.min < rpc_max) {
    tr.disparity_min = std::max(range.min, rpc_min);
    tr.disparity_max = std::min(range.max, rpc_max);
  }
}

// The common frame: the union of the tiles' rectified cores, shifted to
// (0, 0); then each tile's footprints in it and the plan's totals.
void frame_and_footprints(const std::vector<TileGeometry>& geo, RectificationPlan& plan) {
  Rect frame{};
  for (auto& tr : plan.tiles) {
    std::vector<Vector2d> pts;
    for (const auto& c : corners(tr.core)) pts.push_back(apply(tr.H1, c));
    frame = frame.unite(bounding_rect(pts));
  }
  const Matrix3d T0 = translation(-double(frame.x), -double(frame.y));
  plan.width = frame.width;
  plan.height = frame.height;
  plan.disparity_min = plan.rpc_disparity_min = std::numeric_limits<double>::infinity();
  plan.disparity_max = plan.rpc_disparity_max = -plan.disparity_min;
  for (std::size_t id = 0; id < plan.tiles.size(); ++id) {
    auto& tr = plan.tiles[id];
    tr.H1 = T0 * tr.H1;
    tr.H2 = T0 * tr.H2;
    std::vector<Vector2d> pts;
    for (const auto& c : corners(geo[id].tile.read)) pts.push_back(apply(tr.H1, c));
    tr.footprint1 = bounding_rect(pts);
    const i64 lo = static_cast<i64>(std::floor(tr.disparity_min)), hi = static_cast<i64>(std::ceil(tr.disparity_max));
    // Secondary pixels of the tile: reference columns shifted by D in [lo, hi].
    tr.footprint2 = Rect{tr.footprint1.x + lo, tr.footprint1.y, tr.footprint1.width + (hi - lo), tr.footprint1.height};
    plan.disparity_min = std::min(plan.disparity_min, tr.disparity_min);
    plan.disparity_max = std::max(plan.disparity_max, tr.disparity_max);
    plan.rpc_disparity_min = std::min(plan.rpc_disparity_min, tr.rpc_disparity_min);
    plan.rpc_disparity_max = std::max(plan.rpc_disparity_max, tr.rpc_disparity_max);
    plan.fallback_tiles += tr.fallback;
    plan.borrowed_tiles += tr.borrowed;
    plan.v_departed_tiles += tr.v_departed;
  }
}

}  // namespace

// The heights must lie where the RPCs were fitted: within twice the height
// scale of the height offset (normalized heights in [-2, 2]; RPC00B
// polynomials are fitted on [-1, 1] and diverge quickly beyond).
void check_heights_in_rpc_domain(const StereoImage& image, double h_min, double h_max) {
  const geometry::RpcModel& r = image.rpc;
  const double lo = r.height_off - 2 * std::abs(r.height_scale), hi = r.height_off + 2 * std::abs(r.height_scale);
  if (h_min < lo || h_max > hi)
    fail_input("rectify: heights [", h_min, ", ", h_max, "] m leave the RPC's domain of ", image.name, " ([", lo, ", ",
               hi, "] m: its height offset ", r.height_off, " +- 2 x its scale ", r.height_scale, ")");
}

RectificationPlan plan_rectification(const StereoImage& ref, const StereoImage& sec, const RectifyOptions& options) {
  const Stopwatch watch;
  options.validate();
  check_heights_in_rpc_domain(ref, options.height_min, options.height_max);
  check_heights_in_rpc_domain(sec, options.height_min, options.height_max);
  TESSERA_ASSERT(ref.pixels && sec.pixels, "rectify: missing images");
  const CommonFrame f = chip_frame(ref, sec, options);
  // Each tile's height range: the DEM's heights under it when a DEM is
  // given, else the scene's range.
  std::shared_ptr<const HeightCells> dem_heights;
  if (!options.dem.empty()) dem_heights = std::make_shared<const HeightCells>(height_cells_from_dem(ref, options));
  RectificationPlan plan;
  const std::vector<TileGeometry> geo = tile_geometries(ref, sec, options, f.h_mid, dem_heights, plan.stream);

  for (const auto& g : geo) {
    plan.tiles_cols = std::max(plan.tiles_cols, g.tile.col + 1);
    plan.tiles_rows = std::max(plan.tiles_rows, g.tile.row + 1);
  }
  plan.tiles.resize(geo.size());
  std::vector<std::vector<Match>> used(geo.size());
  for (std::size_t id = 0; id < geo.size(); ++id) {
    const TileGeometry& g = geo[id];
    auto& tr = plan.tiles[id];
    if (!g.problem.empty() && g.problem.find("localize") != std::string::npos)
      fail_input("rectify: tile ", id, " ", to_string(g.tile.core), " of ", ref.name, ": ", g.problem);
    tr.id = g.tile.id;
    tr.core = g.tile.core;
    tr.secondary_window = g.secondary_window;
    tr.height_min = g.heights.lo;
    tr.height_max = g.heights.hi;
    tr.S1 = g.S1;
    tr.S2 = g.S2;
    tr.affine_error_px = g.affine_error_px;
    tr.sift_matches = g.matches;
    tr.matches = static_cast<i64>(g.matches.size());
    tr.rejected_matches = g.rejected;
    used[id] = matches_to_use(geo, id, options, tr);
    fit_vertical_correction(g, used[id], tr);
  }
  replace_departing_corrections(ref, sec, f.h_mid, options, geo, used, plan.tiles);
  for (std::size_t id = 0; id < geo.size(); ++id) place_tile(f, geo[id], plan.tiles[id]);
  flatten_mid_height_disparity(ref, sec, f.h_mid, plan.tiles);
  for (std::size_t id = 0; id < geo.size(); ++id) tile_disparity_range(ref, sec, options, geo[id], used[id], plan.tiles[id]);
  frame_and_footprints(geo, plan);
  plan.seconds = watch.seconds();
  return plan;
}

nlohmann::json RectificationPlan::to_json() const {
  nlohmann::json tiles_json = nlohmann::json::array();
  for (const auto& t : tiles) {
    tiles_json.push_back({{"id", t.id},
                          {"core", rect_json(t.core)},
                          {"secondary_window", rect_json(t.secondary_window)},
                          {"height_range_m", {t.height_min, t.height_max}},
                          {"S1", matrix_json(t.S1)},
                          {"S2", matrix_json(t.S2)},
                          {"V", matrix_json(t.V)},
                          {"H1", matrix_json(t.H1)},
                          {"H2", matrix_json(t.H2)},
                          {"footprint_reference", rect_json(t.footprint1)},
                          {"footprint_secondary", rect_json(t.footprint2)},
                          {"matches", t.matches},
                          {"rejected_matches", t.rejected_matches},
                          {"matches_used", t.matches_used},
                          {"borrowed_neighbour_matches", t.borrowed},
                          {"fallback", t.fallback},
                          {"fallback_reason", t.fallback_reason},
                          {"disparity_range", {t.disparity_min, t.disparity_max}},
                          {"rpc_disparity_range", {t.rpc_disparity_min, t.rpc_disparity_max}},
                          {"row_rms_before_px", t.row_rms_before_px},
                          {"row_rms_after_px", t.row_rms_after_px},
                          {"shear_dropped", t.shear_dropped},
                          {"v_departed", t.v_departed},
                          {"v_departure_px", t.v_departure_px},
                          {"affine_error_px", t.affine_error_px}});
  }
  return {{"rectified_width", width},
          {"rectified_height", height},
          {"tile_grid", {tiles_cols, tiles_rows}},
          {"disparity_range", {disparity_min, disparity_max}},
          {"rpc_disparity_range", {rpc_disparity_min, rpc_disparity_max}},
          {"fallback_tiles", fallback_tiles},
          {"borrowed_tiles", borrowed_tiles},
          {"v_departed_tiles", v_departed_tiles},
          {"tile_size", {stream.tile_width, stream.tile_height}},
          {"fit", stream.fit},
          {"convention",
           "H1, H2 map unrectified (x, y, 1) to the common rectified frame; S1, S2, V are the tile's "
           "rectification before its translation; pixel centres at integers; D = x_sec - x_ref"},
          {"seconds", seconds},
          {"tiles", tiles_json}};
}

namespace {

// Bilinear sample of a 2-band map raster at (x, y): NaN when outside or a
// touched value is NaN.
Vector2d sample_map(const RasterSource& map, double x, double y) {
  const RasterInfo info = map.info();
  const i64 x0 = static_cast<i64>(std::floor(x)), y0 = static_cast<i64>(std::floor(y));
  if (x0 < 0 || y0 < 0 || x0 + 1 >= info.width || y0 + 1 >= info.height) return Vector2d(NAN, NAN);
  const Rect w{x0, y0, 2, 2};
  Image<float> mx(w), my(w);
  map.read(0, w, AnyView::of(mx.view()));
  map.read(1, w, AnyView::of(my.view()));
  const auto s = raster::sample_map_bilinear(mx.cview(), my.cview(), x, y);
  return Vector2d(s[0], s[1]);
}

// Largest |m(i-1) - 2 m(i) + m(i+1)| of both map bands along a line crossing
// a seam: vertical seams at column c (rows y0..y1), read as a 3-wide strip.
double seam_jump(const RasterSource& map, const Rect& strip, bool vertical_seam) {
  const Rect w = strip.intersect(map.info().extent());
  if (w.width < 3 && vertical_seam) return 0;
  if (w.height < 3 && !vertical_seam) return 0;
  double worst = 0;
  for (int b = 0; b < 2; ++b) {
    Image<float> m(w);
    map.read(b, w, AnyView::of(m.view()));
    if (vertical_seam) {
      for (i64 y = w.y; y < w.bottom(); ++y)
        for (i64 x = w.x + 1; x + 1 < w.right(); ++x) {
          const double d = double(m(x - 1, y)) - 2.0 * m(x, y) + double(m(x + 1, y));
          if (std::isfinite(d)) worst = std::max(worst, std::abs(d));
        }
    } else {
      for (i64 y = w.y + 1; y + 1 < w.bottom(); ++y)
        for (i64 x = w.x; x < w.right(); ++x) {
          const double d = double(m(x, y - 1)) - 2.0 * m(x, y) + double(m(x, y + 1));
          if (std::isfinite(d)) worst = std::max(worst, std::abs(d));
        }
    }
  }
  return worst;
}

// Sub-pixel refinement of a match between two rectified chips by normalised
// cross-correlation: the reference patch (radius r) at the rounded p1 is
// compared with secondary patches at integer offsets around the
// correspondingly shifted p2; a parabola through the best score and its
// neighbours gives the sub-pixel position in x and y. SIFT keypoints are
// localized to a few tenths of a pixel; this brings the measured row
// difference down to what the rectification really leaves. Returns false
// when a patch leaves its window or the best score is below min_ncc.
bool refine_ncc(View<const float> a, View<const float> b, Match& m, int r = 7, int search = 2, double min_ncc = 0.8) {
  const i64 px = static_cast<i64>(std::lround(m.p1.x())), py = static_cast<i64>(std::lround(m.p1.y()));
  const Vector2d q0 = m.p2 + (Vector2d(double(px), double(py)) - m.p1);
  const i64 qx = static_cast<i64>(std::lround(q0.x())), qy = static_cast<i64>(std::lround(q0.y()));
  if (!a.rect().contains(Rect{px - r, py - r, 2 * r + 1, 2 * r + 1})) return false;
  if (!b.rect().contains(Rect{qx - r - search - 1, qy - r - search - 1, 2 * (r + search + 1) + 1, 2 * (r + search + 1) + 1}))
    return false;
  const int n = (2 * r + 1) * (2 * r + 1);
  double ma = 0, va = 0;
  for (int dy = -r; dy <= r; ++dy)
    for (int dx = -r; dx <= r; ++dx) ma += a(px + dx, py + dy);
  ma /= n;
  for (int dy = -r; dy <= r; ++dy)
    for (int dx = -r; dx <= r; ++dx) va += (a(px + dx, py + dy) - ma) * (a(px + dx, py + dy) - ma);
  if (!(va > 1e-9)) return false;
  const int side = 2 * (search + 1) + 1;
  std::vector<double> score(static_cast<std::size_t>(side * side), -2.0);
  auto ncc_at = [&](i64 cx, i64 cy) {
    double mb = 0, vb = 0, cov = 0;
    for (int dy = -r; dy <= r; ++dy)
      for (int dx = -r; dx <= r; ++dx) mb += b(cx + dx, cy + dy);
    mb /= n;
    for (int dy = -r; dy <= r; ++dy)
      for (int dx = -r; dx <= r; ++dx) {
        const double u = a(px + dx, py + dy) - ma, v = b(cx + dx, cy + dy) - mb;
        cov += u * v;
        vb += v * v;
      }
    return vb > 1e-9 ? cov / std::sqrt(va * vb) : -2.0;
  };
  int best = -1;
  double best_score = -2;
  for (int oy = -search - 1; oy <= search + 1; ++oy)
    for (int ox = -search - 1; ox <= search + 1; ++ox) {
      const double sc = ncc_at(qx + ox, qy + oy);
      score[static_cast<std::size_t>((oy + search + 1) * side + ox + search + 1)] = sc;
      if (std::abs(ox) <= search && std::abs(oy) <= search && sc > best_score) {
        best_score = sc;
        best = (oy + search + 1) * side + ox + search + 1;
      }
    }
  if (best < 0 || best_score < min_ncc) return false;
  const int bx = best % side, by = best / side;
  auto sc = [&](int x, int y) { return score[static_cast<std::size_t>(y * side + x)]; };
  auto vertex = [](double l, double c, double rr) {
    const double den = l - 2 * c + rr;
    return den < 0 ? 0.5 * (l - rr) / den : 0.0;
  };
  const double sx = vertex(sc(bx - 1, by), sc(bx, by), sc(bx + 1, by));
  const double sy = vertex(sc(bx, by - 1), sc(bx, by), sc(bx, by + 1));
  m.p1 = Vector2d(double(px), double(py));
  m.p2 = Vector2d(double(qx + bx - search - 1) + sx, double(qy + by - search - 1) + sy);
  return true;
}

}  // namespace

RectificationEvaluation evaluate_rectification(const StereoImage& ref, const StereoImage& sec,
                                               const RectifyOptions& options, const RectificationPlan& plan,
                                               const RasterSource& ref_forward, const RasterSource& sec_forward,
                                               const RasterSource& ref_inverse, const RasterSource& sec_inverse,
                                               const RasterSource& ref_rectified, const RasterSource& sec_rectified) {
  RectificationEvaluation ev;
  const RasterInfo ri = ref.pixels->info(), si = sec.pixels->info();

  // About 4000 world points: a 20 x 20 grid over the reference at 10 heights.
  constexpr int kGrid = 20, kHeights = 10;
  std::vector<double> signed_dy;
  for (int j = 0; j < kGrid; ++j)
    for (int i = 0; i < kGrid; ++i)
      for (int k = 0; k < kHeights; ++k) {
        const Vector2d p((double(i) + 0.5) / kGrid * double(ri.width - 1), (double(j) + 0.5) / kGrid * double(ri.height - 1));
        const double h = options.height_min + (options.height_max - options.height_min) * double(k) / (kHeights - 1);
        double lon, lat;
        if (!localize_at(ref.rpc, p, h, lon, lat)) continue;
        const Vector2d p_img = ref.rpc.project(lon, lat, h);
        const Vector2d q_img = sec.rpc.project(lon, lat, h);
        if (!Rect{0, 0, si.width, si.height}.contains(static_cast<i64>(std::floor(q_img.x())),
                                                     static_cast<i64>(std::floor(q_img.y()))))
          continue;
        const Vector2d pr = sample_map(ref_inverse, p_img.x(), p_img.y());
        const Vector2d qr = sample_map(sec_inverse, q_img.x(), q_img.y());
        if (!pr.allFinite() || !qr.allFinite()) continue;
        signed_dy.push_back(pr.y() - qr.y());
      }
  if (signed_dy.empty())
    fail_input("rectify: no world point of the evaluation grid (the chips over the height range [",
               options.height_min, ", ", options.height_max,
               "] m) projects into both rectified chips: the images do not overlap at these heights");
  const RowStats rpc = row_stats(signed_dy);
  ev.points = rpc.count;
  ev.mean_dy = rpc.mean_abs;
  ev.median_dy = rpc.median_abs;
  ev.p95_dy = rpc.p95_abs;
  ev.max_dy = rpc.max_abs;
  ev.mean_signed_dy = rpc.mean_signed;
  ev.histogram_edges = {0, 0.05, 0.1, 0.2, 0.3, 0.5, 1, 2, 5};
  ev.histogram.assign(ev.histogram_edges.size(), 0);  // last bin: >= 5 px
  for (double sd : signed_dy) {
    const double d = std::abs(sd);
    std::size_t b = ev.histogram_edges.size() - 1;
    for (std::size_t e = 1; e < ev.histogram_edges.size(); ++e)
      if (d < ev.histogram_edges[e]) {
        b = e - 1;
        break;
      }
    ++ev.histogram[b];
  }

  // SIFT between the rectified chips on 3 x 3 windows spread over the
  // frame; the secondary window is widened by the disparity range. Streamed:
  // a grid of 3 x 3 one-pixel tiles carries the nine jobs (in the order of
  // the windows, row by row), each tile's plan giving its windows and the
  // SIFT memory they need.
  std::vector<double> sift_dy, refined_dy;
  {
    const Rect frame = ref_rectified.info().extent();
    // The window side: the plan's tile side, smaller when the budget cannot
    // hold SIFT on such a window and its widened secondary (each window is
    // one tile in flight).
    i64 win = std::min<i64>(plan.stream.tile_width > 0 ? plan.stream.tile_width : options.tile,
                            std::min(plan.width, plan.height));
    const i64 widen = std::max<i64>(0, -static_cast<i64>(std::floor(plan.disparity_min))) +
                      std::max<i64>(0, static_cast<i64>(std::ceil(plan.disparity_max)));
    while (win > 64 && geometry::sift_match_bytes(Rect{0, 0, win, win}, Rect{0, 0, win + widen, win}, options.sift) >
                           options.stream.memory_budget / 2)
      win -= 16;
    ev.sift_window_px = win;
    const i64 widen_left = std::max<i64>(0, -static_cast<i64>(std::floor(plan.disparity_min)));
    const i64 widen_right = std::max<i64>(0, static_cast<i64>(std::ceil(plan.disparity_max)));
    const Rect sec_frame = sec_rectified.info().extent();
    struct RowDifferences {
      std::vector<double> sift, refined;
      void operator+=(const RowDifferences& o) {
        sift.insert(sift.end(), o.sift.begin(), o.sift.end());
        refined.insert(refined.end(), o.refined.begin(), o.refined.end());
      }
    };
    geometry::SiftMatchOptions mo = options.sift;
    mo.prior_F.reset();
    const i64 W = plan.width, H = plan.height;
    const Kernel<RowDifferences> kernel{
        .spec = {.name = "rectified-sift-rows",
                 .inputs = {{.name = "reference", .edge = EdgePolicy::Nodata, .window = Window::Planned},
                            {.name = "secondary", .edge = EdgePolicy::Nodata, .window = Window::Planned}}},
        .plan =
            [=](const PlanContext& p) {
              const i64 x = (W - win) * p.tile.col / 2, y = (H - win) * p.tile.row / 2;
              const Rect w1 = Rect{x, y, win, win}.intersect(frame);
              const Rect w2 = w1.expanded(widen_left, 0, widen_right, 0).intersect(sec_frame);
              if (w1.empty() || w2.empty()) return TilePlan{.windows = {Rect{}, Rect{}}};
              return TilePlan{.windows = {w1, w2}, .tile_bytes = geometry::sift_match_bytes(w1, w2, mo)};
            },
        .run =
            [mo](const auto&, const TileInputs& in, const TileOutputs&) {
              const View<const float> a = in.get<float>(0), b = in.get<float>(1);
              RowDifferences d;
              if (a.empty() || b.empty()) return d;
              try {
                const auto m = geometry::match_sift(a, b, mo);
                for (Match mm : m.matches) {
                  d.sift.push_back(mm.p1.y() - mm.p2.y());
                  if (refine_ncc(a, b, mm)) d.refined.push_back(mm.p1.y() - mm.p2.y());
                }
              } catch (const InputError&) {
                // A window without texture has nothing to say here.
              }
              return d;
            }};
    StreamOptions so = options.stream;
    so.extent = Rect{0, 0, 3, 3};
    so.tile_width = so.tile_height = 1;
    const RowDifferences d = stream(kernel, {&ref_rectified, &sec_rectified}, {}, so).summary;
    sift_dy = d.sift;
    refined_dy = d.refined;
  }
  const RowStats sift = row_stats(sift_dy), refined = row_stats(refined_dy);
  ev.sift_matches = sift.count;
  ev.sift_mean_dy = sift.mean_abs;
  ev.sift_median_dy = sift.median_abs;
  ev.sift_mean_signed_dy = sift.mean_signed;
  ev.refined_matches = refined.count;
  ev.refined_mean_dy = refined.mean_abs;
  ev.refined_median_dy = refined.median_abs;
  ev.refined_mean_signed_dy = refined.mean_signed;

  // Seams: second differences of the stitched maps across footprint borders,
  // and how far two neighbouring tiles' maps disagree in their overlap.
  for (const auto& t : plan.tiles) {
    for (int view = 0; view < 2; ++view) {
      const RasterSource& fwd = view == 0 ? ref_forward : sec_forward;
      const Rect fp = view == 0 ? t.footprint1 : t.footprint2;
      ev.max_seam_jump_px = std::max(ev.max_seam_jump_px, seam_jump(fwd, Rect{fp.x - 1, fp.y, 3, fp.height}, true));
      ev.max_seam_jump_px = std::max(ev.max_seam_jump_px, seam_jump(fwd, Rect{fp.right() - 2, fp.y, 3, fp.height}, true));
      ev.max_seam_jump_px = std::max(ev.max_seam_jump_px, seam_jump(fwd, Rect{fp.x, fp.y - 1, fp.width, 3}, false));
      ev.max_seam_jump_px = std::max(ev.max_seam_jump_px, seam_jump(fwd, Rect{fp.x, fp.bottom() - 2, fp.width, 3}, false));
    }
  }
  const i64 cols = plan.tiles_cols;
  for (const auto& a : plan.tiles) {
    for (const i64 nb : {a.id + 1, a.id + cols}) {
      if (nb >= static_cast<i64>(plan.tiles.size())) continue;
      if (nb == a.id + 1 && (a.id % cols) == cols - 1) continue;
      const auto& b = plan.tiles[static_cast<std::size_t>(nb)];
      for (int view = 0; view < 2; ++view) {
        const Rect common = view == 0 ? a.footprint1.intersect(b.footprint1) : a.footprint2.intersect(b.footprint2);
        if (common.empty()) continue;
        const Matrix3d Ha = (view == 0 ? a.H1 : a.H2).inverse(), Hb = (view == 0 ? b.H1 : b.H2).inverse();
        for (const auto& c : corners(common))
          ev.max_tile_disagreement_px = std::max(ev.max_tile_disagreement_px, (apply(Ha, c) - apply(Hb, c)).norm());
      }
    }
  }
  return ev;
}

nlohmann::json RectificationEvaluation::to_json() const {
  return {{"rectification_error_px",
           {{"points", points},
            {"mean", mean_dy},
            {"median", median_dy},
            {"p95", p95_dy},
            {"max", max_dy},
            {"mean_signed", mean_signed_dy},
            {"histogram_edges_px", histogram_edges},
            {"histogram", histogram},
            {"definition",
             "world points on a 3D grid projected with the RPCs into both unrectified chips, through the "
             "inverse maps; |y_ref - y_sec| in rectified pixels"}}},
          {"sift_rows_px",
           {{"window_px", sift_window_px},
            {"matches", sift_matches},
            {"mean", sift_mean_dy},
            {"median", sift_median_dy},
            {"mean_signed", sift_mean_signed_dy},
            {"ncc_refined",
             {{"matches", refined_matches},
              {"mean", refined_mean_dy},
              {"median", refined_median_dy},
              {"mean_signed", refined_mean_signed_dy},
              {"definition", "SIFT matches refined to sub-pixel by 15 x 15 normalised cross-correlation (NCC >= 0.8)"}}}}},
          {"seams",
           {{"max_second_difference_px", max_seam_jump_px}, {"max_tile_disagreement_px", max_tile_disagreement_px}}}};
}

std::string RectifySummary::brief() const {
  std::ostringstream out;
  out << "rectified " << plan.width << " x " << plan.height << " from " << plan.tiles.size() << " tiles ("
      << plan.fallback_tiles << " RPC-only, " << plan.borrowed_tiles << " with neighbours' matches, "
      << plan.v_departed_tiles << " with their neighbours' vertical correction); "
      << "row error mean " << evaluation.mean_dy << " px, p95 " << evaluation.p95_dy << " px over "
      << evaluation.points << " points; SIFT rows " << evaluation.sift_mean_dy << " px over " << evaluation.sift_matches
      << " matches (NCC-refined " << evaluation.refined_mean_dy << " px over " << evaluation.refined_matches
      << "); disparity [" << plan.disparity_min << ", " << plan.disparity_max << "]; " << seconds << " s";
  return out.str();
}

nlohmann::json RectifySummary::to_json() const {
  return {{"rectified_width", plan.width},
          {"rectified_height", plan.height},
          {"tiles", plan.tiles.size()},
          {"fallback_tiles", plan.fallback_tiles},
          {"v_departed_tiles", plan.v_departed_tiles},
          {"disparity_range", {plan.disparity_min, plan.disparity_max}},
          {"evaluation", evaluation.to_json()},
          {"seconds",
           {{"plan", plan_seconds},
            {"maps", maps_seconds},
            {"inverse_maps", inverse_seconds},
            {"resample", resample_seconds},
            {"evaluation", eval_seconds},
            {"total", seconds}}}};
}

std::vector<fs::path> rectify_outputs(const fs::path& out_dir) {
  std::vector<fs::path> files;
  for (const char* name : {"ref_rect.tif", "sec_rect.tif", "ref_map.tif", "sec_map.tif", "ref_invmap.tif",
                           "sec_invmap.tif", "tiles.json", "rect_eval.json", "pair.json"})
    files.push_back(out_dir / name);
  return files;
}

RectifySummary rectify_pair(const StereoImage& ref, const StereoImage& sec, const RectifyOptions& options,
                            const fs::path& out_dir) {
  const auto start = Clock::now();
  options.validate();
  std::error_code ec;
  fs::create_directories(out_dir / "work", ec);
  if (ec) fail_input(out_dir.string(), ": cannot create the output folder: ", ec.message());
  // A run that fails before its first scratch file leaves no empty work/.
  struct RemoveIfEmpty {
    fs::path folder;
    ~RemoveIfEmpty() {
      std::error_code ignored;
      if (fs::is_empty(folder, ignored)) fs::remove(folder, ignored);
    }
  } work_guard{out_dir / "work"};
  RectifySummary s;
  s.plan = plan_rectification(ref, sec, options);
  s.plan_seconds = s.plan.seconds;
  const RectificationPlan& plan = s.plan;
  const fs::path work = out_dir / "work";
  const RasterInfo ri = ref.pixels->info(), si = sec.pixels->info();

  auto new_chip = [&](const std::string& name, i64 w, i64 h, int bands) {
    ChipInfo info;
    info.width = w;
    info.height = h;
    info.bands = bands;
    info.type = PixelType::F32;
    info.block_width = info.block_height = std::min<i64>(options.stream.tile_width, 500);
    return ChipFile::create(work / name, info);
  };

  // Forward maps stitched from the tiles.
  auto t0 = Clock::now();
  auto ref_map = new_chip("ref_map.chip", plan.width, plan.height, 2);
  auto sec_map = new_chip("sec_map.chip", plan.width, plan.height, 2);
  raster::MapAveragingOptions mao;
  mao.weight = options.map_weight;
  mao.stream = options.stream;
  std::vector<raster::TileMapPiece> ref_pieces, sec_pieces;
  for (const auto& t : plan.tiles) {
    ref_pieces.push_back(raster::TileMapPiece{t.footprint1, to_row_major(t.H1.inverse())});
    sec_pieces.push_back(raster::TileMapPiece{t.footprint2, to_row_major(t.H2.inverse())});
  }
  raster::average_tile_maps(ref_pieces, *ref_map, mao);
  raster::average_tile_maps(sec_pieces, *sec_map, mao);
  s.maps_seconds = since(t0);

  // Inverse maps on the unrectified grids.
  t0 = Clock::now();
  auto ref_inv = new_chip("ref_invmap.chip", ri.width, ri.height, 2);
  auto sec_inv = new_chip("sec_invmap.chip", si.width, si.height, 2);
  raster::MapInversionOptions mio;
  mio.stream = options.stream;
  raster::invert_map(*ref_map, *ref_inv, mio);
  raster::invert_map(*sec_map, *sec_inv, mio);
  s.inverse_seconds = since(t0);

  // Rectified chips.
  t0 = Clock::now();
  auto ref_rect = new_chip("ref_rect.chip", plan.width, plan.height, 1);
  auto sec_rect = new_chip("sec_rect.chip", plan.width, plan.height, 1);
  raster::RemapOptions ro;
  ro.interpolation = options.interpolation;
  ro.stream = options.stream;
  raster::remap(*ref.pixels, *ref_map, *ref_rect, ro);
  raster::remap(*sec.pixels, *sec_map, *sec_rect, ro);
  s.resample_seconds = since(t0);

  t0 = Clock::now();
  s.evaluation = evaluate_rectification(ref, sec, options, plan, *ref_map, *sec_map, *ref_inv, *sec_inv, *ref_rect,
                                        *sec_rect);
  s.eval_seconds = since(t0);

  // Publish: GeoTIFFs (each written under a temporary name), then manifests.
  raster::GeoTiffOptions gto;
  gto.compression = raster::Compression::Zstd;
  gto.threads = options.stream.threads > 0 ? options.stream.threads : 2;
  raster::export_geotiff(*ref_rect, out_dir / "ref_rect.tif", gto);
  raster::export_geotiff(*sec_rect, out_dir / "sec_rect.tif", gto);
  raster::export_geotiff(*ref_map, out_dir / "ref_map.tif", gto);
  raster::export_geotiff(*sec_map, out_dir / "sec_map.tif", gto);
  raster::export_geotiff(*ref_inv, out_dir / "ref_invmap.tif", gto);
  raster::export_geotiff(*sec_inv, out_dir / "sec_invmap.tif", gto);
  s.seconds = since(start);
  write_json_atomically(plan.to_json(), out_dir / "tiles.json");
  write_json_atomically(pair_manifest({ref.name, ri.width, ri.height, ref.rpc}, {sec.name, si.width, si.height, sec.rpc}, options.height_min,
                                      options.height_max, plan.width, plan.height),
                        out_dir / "pair.json");
  nlohmann::json eval = s.evaluation.to_json();
  eval["summary"] = s.to_json();
  write_json_atomically(eval, out_dir / "rect_eval.json");
  ref_map.reset();
  sec_map.reset();
  ref_inv.reset();
  sec_inv.reset();
  ref_rect.reset();
  sec_rect.reset();
  fs::remove_all(work, ec);
  return s;
}

}  // namespace tessera::stereo
