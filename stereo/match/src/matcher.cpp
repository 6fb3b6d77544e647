// SGM and OpenCV StereoSGBM as tile kernels streamed over raster pairs.
#include "tessera/stereo/matcher.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <deque>
#include <fstream>
#include <sstream>

#include <nlohmann/json.hpp>

#include "tessera/core/error.hpp"
#include "tessera/core/reduce.hpp"
#include "tessera/core/timer.hpp"
#include "tessera/core/units.hpp"
#include "tessera/core/chip_file.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "tessera/raster/quicklook.hpp"
#include "tessera/stereo/rectify.hpp"

namespace tessera::stereo {

DisparityRangeGrid::DisparityRangeGrid(i64 width, i64 height, i64 cell) : width_(width), height_(height), cell_(cell) {
  if (width <= 0 || height <= 0 || cell <= 0)
    fail_input("disparity range grid: size ", width, " x ", height, " and cell ", cell, " must be positive");
  cols_ = (width + cell - 1) / cell;
  rows_ = (height + cell - 1) / cell;
  cells_.assign(static_cast<std::size_t>(cols_ * rows_), DisparityRange{});
}

const DisparityRange& DisparityRangeGrid::at(i64 col, i64 row) const {
  TESSERA_ASSERT(col >= 0 && row >= 0 && col < cols_ && row < rows_, "cell (", col, ", ", row, ") outside ", cols_,
                 " x ", rows_);
  return cells_[static_cast<std::size_t>(row * cols_ + col)];
}

void DisparityRangeGrid::set(i64 col, i64 row, const DisparityRange& r) {
  TESSERA_ASSERT(col >= 0 && row >= 0 && col < cols_ && row < rows_, "cell (", col, ", ", row, ") outside ", cols_,
                 " x ", rows_);
  cells_[static_cast<std::size_t>(row * cols_ + col)] = r;
}

void DisparityRangeGrid::include(i64 col, i64 row, const DisparityRange& r) { set(col, row, at(col, row).unite(r)); }

DisparityRange DisparityRangeGrid::over(const Rect& pixels) const {
  DisparityRange out;
  const Rect r = pixels.intersect(Rect{0, 0, cols_ * cell_, rows_ * cell_});
  if (r.empty()) return out;
  for (i64 row = r.y / cell_; row <= (r.bottom() - 1) / cell_; ++row)
    for (i64 col = r.x / cell_; col <= (r.right() - 1) / cell_; ++col) out = out.unite(at(col, row));
  return out;
}

DisparityRange DisparityRangeGrid::overall() const {
  DisparityRange out;
  for (const auto& c : cells_) out = out.unite(c);
  return out;
}

i64 DisparityRangeGrid::known_cells() const {
  return static_cast<i64>(std::count_if(cells_.begin(), cells_.end(), [](const auto& c) { return !c.empty(); }));
}

void DisparityRangeGrid::fill_unknown_from_nearest() {
  // Breadth-first from every known cell at once: each empty cell takes the
  // range of the cell it is first reached from.
  std::deque<i64> queue;
  for (i64 i = 0; i < cols_ * rows_; ++i)
    if (!cells_[static_cast<std::size_t>(i)].empty()) queue.push_back(i);
  while (!queue.empty()) {
    const i64 i = queue.front();
    queue.pop_front();
    const i64 c = i % cols_, r = i / cols_;
    const std::array<std::array<i64, 2>, 4> steps{{{c - 1, r}, {c + 1, r}, {c, r - 1}, {c, r + 1}}};
    for (const auto& [nc, nr] : steps) {
      if (nc < 0 || nr < 0 || nc >= cols_ || nr >= rows_) continue;
      auto& n = cells_[static_cast<std::size_t>(nr * cols_ + nc)];
      if (!n.empty()) continue;
      n = cells_[static_cast<std::size_t>(i)];
      queue.push_back(nr * cols_ + nc);
    }
  }
}

std::string matcher_algo_name(MatcherAlgo a) {
  switch (a) {
    case MatcherAlgo::Sgm: return "sgm";
    case MatcherAlgo::Mgm: return "mgm";
    case MatcherAlgo::OpenCvSgbm: return "opencv-sgbm";
  }
  return "?";
}

MatcherAlgo parse_matcher_algo(const std::string& name) {
  if (name == "sgm") return MatcherAlgo::Sgm;
  if (name == "mgm") return MatcherAlgo::Mgm;
  if (name == "opencv-sgbm") return MatcherAlgo::OpenCvSgbm;
  fail_input("unknown matcher '", name, "': allowed are sgm, mgm, opencv-sgbm");
}

bool runs_sgm_match(MatcherAlgo a) { return a != MatcherAlgo::OpenCvSgbm; }

SgmOptions MatcherOptions::sgm_options() const { return sgm_options(DisparityRange{dmin, dmax}); }

SgmOptions MatcherOptions::sgm_options(const DisparityRange& r) const {
  SgmOptions o = algo == MatcherAlgo::Mgm ? mgm : sgm;
  o.dmin = r.min;
  o.dmax = r.max;
  return o;
}

OpenCvSgbmOptions MatcherOptions::opencv_options() const { return opencv_options(DisparityRange{dmin, dmax}); }

OpenCvSgbmOptions MatcherOptions::opencv_options(const DisparityRange& r) const {
  OpenCvSgbmOptions o = opencv;
  o.dmin = r.min;
  o.dmax = r.max;
  return o;
}

DisparityRange MatcherOptions::tile_range(const Rect& window) const {
  if (ranges.is_set()) {
    const DisparityRange r = ranges.over(window);
    if (!r.empty()) return r.widened(range_margin);
  }
  return DisparityRange{dmin, dmax};
}

namespace {

// A nested algorithm's range is not an option of the matcher: it must be
// left at its default or equal the matcher's [dmin, dmax].
void validate_nested_range(const char* name, const DisparityRange& nested, const DisparityRange& default_range,
                           const DisparityRange& matcher) {
  if (nested != default_range && nested != matcher)
    fail_input("matcher options ", name, ".dmin, ", name, ".dmax = [", nested.min, ", ", nested.max,
               "]: not read by the matcher, whose range is dmin, dmax = [", matcher.min, ", ", matcher.max,
               "] (or ranges); leave them at their default [", default_range.min, ", ", default_range.max,
               "] or equal to [dmin, dmax]");
}

}  // namespace

void MatcherOptions::validate() const {
  if (dmin > dmax) fail_input("matcher option dmin = ", dmin, ": must be <= dmax = ", dmax);
  if (dmin < -2000) fail_input("matcher option dmin = ", dmin, ": must be >= -2000");
  if (dmax > 2000) fail_input("matcher option dmax = ", dmax, ": must be <= 2000");
  if (range_margin < 0 || range_margin > 500)
    fail_input("matcher option range_margin = ", range_margin, ": must lie in 0..500");
  if (ranges.is_set()) {
    const DisparityRange all = ranges.overall().widened(range_margin);
    if (!all.empty() && (all.min < -2000 || all.max > 2000))
      fail_input("matcher option ranges = [", all.min, ", ", all.max, "] overall (with range_margin = ",
                 range_margin, "): must lie in [-2000, 2000]");
  }
  const SgmOptions sgm_default;
  const OpenCvSgbmOptions opencv_default;
  validate_nested_range("sgm", {sgm.dmin, sgm.dmax}, {sgm_default.dmin, sgm_default.dmax}, {dmin, dmax});
  validate_nested_range("mgm", {mgm.dmin, mgm.dmax}, {sgm_default.dmin, sgm_default.dmax}, {dmin, dmax});
  validate_nested_range("opencv", {opencv.dmin, opencv.dmax}, {opencv_default.dmin, opencv_default.dmax},
                        {dmin, dmax});
  if (path_margin < 0 || path_margin > 4096)
    fail_input("matcher option path_margin = ", path_margin, ": must lie in 0..4096");
  if (right_disparity && !runs_sgm_match(algo))
    fail_input("matcher option right_disparity = true: needs algo = sgm or mgm (algo = ", matcher_algo_name(algo), ")");
  if (runs_sgm_match(algo))
    sgm_options().validate();
  else
    opencv_options().validate();
}

double MatchSummary::mde_per_s() const {
  return seconds > 0 ? double(width) * double(height) * ranges.mean_weighted / seconds / 1e6 : 0.0;
}

std::string MatchSummary::brief() const {
  std::ostringstream o;
  o << matcher_algo_name(algo) << " " << width << "x" << height << " D=" << disparities;
  if (ranges.fallback_tiles < ranges.tiles)  // some tile has a range of its own
    o << " (per tile " << ranges.narrowest << ".." << ranges.widest << ", mean " << ranges.mean << ", "
      << ranges.fallback_tiles << " of " << ranges.tiles << " tiles on the chip-wide range)";
  o << ": valid " << valid << " (" << (width * height > 0 ? 100.0 * valid / double(width * height) : 0.0) << " %), "
    << seconds << " s, " << mde_per_s() << " MDE/s; " << stream.brief();
  return o.str();
}

TileRangeStats TileRangeStats::of_tile(const DisparityRange& range, bool fallback, i64 core_pixels) {
  TileRangeStats s;
  s.tiles = 1;
  s.fallback_tiles = fallback;
  s.envelope = range;
  s.widest = s.narrowest = range.width();
  s.sum_ = range.width();
  s.weighted_sum_ = double(range.width()) * double(core_pixels);
  s.pixels_ = core_pixels;
  s.mean = s.sum_;
  s.mean_weighted = s.widest;
  return s;
}

void TileRangeStats::operator+=(const TileRangeStats& o) {
  if (o.tiles == 0) return;
  narrowest = tiles == 0 ? o.narrowest : std::min(narrowest, o.narrowest);
  widest = std::max(widest, o.widest);
  tiles += o.tiles;
  fallback_tiles += o.fallback_tiles;
  envelope = envelope.unite(o.envelope);
  sum_ += o.sum_;
  weighted_sum_ += o.weighted_sum_;
  pixels_ += o.pixels_;
  mean = sum_ / double(tiles);
  mean_weighted = pixels_ > 0 ? weighted_sum_ / double(pixels_) : 0.0;
}

namespace {

// The largest |D| any tile may use: the right-view disparity's halo.
int largest_abs_disparity(const MatcherOptions& o) {
  const DisparityRange all =
      DisparityRange{o.dmin, o.dmax}.unite(o.ranges.is_set() ? o.ranges.overall().widened(o.range_margin)
                                                             : DisparityRange{});
  return std::max(std::abs(all.min), std::abs(all.max));
}

i64 matcher_halo(const MatcherOptions& o) {
  return o.path_margin + (o.right_disparity ? largest_abs_disparity(o) : 0);
}

// The right input: the left window widened by the disparity range (and
// never narrower than the left window, so the right core is inside).
Rect right_window(const Rect& left, const DisparityRange& r) {
  const i64 x0 = std::min(left.x, left.x + r.min), x1 = std::max(left.right(), left.right() + r.max);
  return Rect{x0, left.y, x1 - x0, left.height};
}

}  // namespace

i64 min_tile_side(const MatcherOptions& options) { return std::max<i64>(64, 2 * options.path_margin); }

MatcherKernel matcher_kernel(const MatcherOptions& options) {
  options.validate();
  const bool sgm = runs_sgm_match(options.algo);
  const double lo = sgm ? options.sgm_options().intensity_min : options.opencv.intensity_min;
  if (std::isnan(lo))
    fail_input("matcher tile kernel: the intensity range must be set (the same for every tile); "
               "match_rasters() computes it from the left raster");
  const i64 halo = matcher_halo(options);
  std::vector<OutputPort> outputs{{.name = "disparity"}};
  if (options.right_disparity) outputs.push_back({.name = "right_disparity"});
  return MatcherKernel{
      // The left window is the tile's core + halo clipped to the raster:
      // paths then start at the raster's edges exactly as in a whole-image
      // run, and edge tiles do not match replicated pixels. The right window
      // follows the tile's own range (NaN outside the raster: no match).
      .spec = {.name = matcher_algo_name(options.algo),
               .halo = halo,
               .inputs = {{.name = "left", .window = Window::Clipped},
                          {.name = "right", .edge = EdgePolicy::Nodata, .window = Window::Planned}},
               .outputs = outputs,
               .min_tile = min_tile_side(options)},
      .plan =
          [options, sgm](const PlanContext& p) {
            MatcherPlan plan;
            const Rect left = p.tile.read;
            plan.range = options.tile_range(left);
            plan.fallback = !options.ranges.is_set() || options.ranges.over(left).empty();
            const Rect right = right_window(left, plan.range);
            plan.windows = {left, right};
            if (sgm)
              plan.worker_bytes =
                  sgm_scratch_bytes(left.width, left.height, right.width, right.height, options.sgm_options(plan.range));
            else
              plan.tile_bytes = opencv_sgbm_bytes(left.width, left.height, options.opencv_options(plan.range));
            return plan;
          },
      .make_state =
          [sgm](const WorkerContext& w) {
            // Not populated: sized for the widest tile, most tiles touch less.
            return MatcherWorkspace{sgm ? PageBuffer(w.worker_bytes) : PageBuffer()};
          },
      .run =
          [options](const auto& ctx, const TileInputs& in, const TileOutputs& out) {
            const View<const float> left = in.get<float>(0);
            const View<const float> right = in.get<float>(1);
            const View<float> disp = out.get<float>(0);
            const DisparityRange& r = ctx.plan.range;
            MatcherTileSummary s;
            if (runs_sgm_match(options.algo)) {
              const View<float> rdisp = options.right_disparity ? out.get<float>(1) : View<float>{};
              PageBuffer& scratch = ctx.state.scratch;
              s.valid = sgm_match<float>(left, right, disp, options.sgm_options(r), rdisp,
                                         std::span<std::byte>(scratch.data(), static_cast<std::size_t>(scratch.size())))
                            .valid;
            } else {
              s.valid = opencv_sgbm_match<float>(left, right, disp, options.opencv_options(r)).valid;
            }
            s.ranges = TileRangeStats::of_tile(r, ctx.plan.fallback, ctx.tile.core.area());
            return s;
          }};
}

std::pair<double, double> intensity_range(const RasterSource& source, const StreamOptions& stream_options) {
  const ValueRange r = raster_range(source, 0, stream_options);
  double lo = r.min, hi = r.max;
  if (!(hi > lo)) {
    lo = std::isfinite(lo) ? lo : 0.0;
    hi = lo + 1.0;
  }
  return {lo, hi};
}

MatchSummary match_rasters(const RasterSource& left, const RasterSource& right, RasterSink& disparity,
                           RasterSink* right_disparity, MatcherOptions options, const StreamOptions& stream_options) {
  const Stopwatch watch;
  options.right_disparity = right_disparity != nullptr;
  options.validate();
  const RasterInfo li = left.info(), ri = right.info(), di = disparity.info();
  if (li.height != ri.height)
    fail_input("match: the left (", left.describe(), ", ", li.width, " x ", li.height, ") and right (",
               right.describe(), ", ", ri.width, " x ", ri.height, ") rasters must have the same number of rows");
  if (di.width != li.width || di.height != li.height || di.type != PixelType::F32)
    fail_input("match: the disparity raster ", disparity.describe(), " must be f32 of ", li.width, " x ", li.height,
               " (the left raster's size)");
  if (right_disparity) {
    const RasterInfo rdi = right_disparity->info();
    if (ri.width != li.width)
      fail_input("match: a right-view disparity needs rasters of the same width (left ", li.width, ", right ",
                 ri.width, ")");
    if (rdi.width != ri.width || rdi.height != ri.height || rdi.type != PixelType::F32)
      fail_input("match: the right disparity raster ", right_disparity->describe(), " must be f32 of ", ri.width,
                 " x ", ri.height, " (the right raster's size)");
  }
  if (options.ranges.is_set() && (options.ranges.width() != li.width || options.ranges.height() != li.height))
    fail_input("match: the disparity range grid covers ", options.ranges.width(), " x ", options.ranges.height(),
               " pixels, the left raster ", left.describe(), " is ", li.width, " x ", li.height);
  SgmOptions& sgm_family = options.algo == MatcherAlgo::Mgm ? options.mgm : options.sgm;
  double& lo = runs_sgm_match(options.algo) ? sgm_family.intensity_min : options.opencv.intensity_min;
  double& hi = runs_sgm_match(options.algo) ? sgm_family.intensity_max : options.opencv.intensity_max;
  if (std::isnan(lo)) std::tie(lo, hi) = intensity_range(left, stream_options);

  MatchSummary summary;
  summary.algo = options.algo;
  summary.width = li.width;
  summary.height = li.height;
  summary.intensity_min = lo;
  summary.intensity_max = hi;
  StreamOptions so = stream_options;
  so.extent = li.extent();
  std::vector<RasterSink*> outs{&disparity};
  if (right_disparity) outs.push_back(right_disparity);
  const auto result = stream(matcher_kernel(options), {&left, &right}, outs, so);
  summary.stream = result.stream;
  summary.valid = result.summary.valid;
  summary.ranges = result.summary.ranges;
  summary.disparities = summary.ranges.widest;
  summary.seconds = watch.seconds();
  return summary;
}

MatchSummary write_disparity(const RasterSource& left, const RasterSource& right, const DisparityOutputs& outputs,
                             const MatcherOptions& options, const StreamOptions& stream_options) {
  if (outputs.disparity.empty()) fail_input("match: no output disparity file given");
  const auto scratch = [&](const std::filesystem::path& beside, const RasterInfo& size) {
    ChipInfo info;
    info.width = size.width;
    info.height = size.height;
    info.type = PixelType::F32;
    info.block_width = info.block_height = std::max<i64>(16, stream_options.tile_width);
    return ChipFile::create_scratch(beside, "disparity", info);
  };
  auto disparity = scratch(outputs.disparity, left.info());
  std::unique_ptr<ChipFile> right_disparity;
  if (!outputs.right_disparity.empty()) right_disparity = scratch(outputs.right_disparity, right.info());
  const MatchSummary s = match_rasters(left, right, *disparity, right_disparity.get(), options, stream_options);
  const DisparityRange used = s.ranges.envelope;

  raster::GeoTiffOptions tiff;
  tiff.nodata = std::numeric_limits<double>::quiet_NaN();
  tiff.metadata = {{"disparity_convention", "D = x_right - x_left (left = reference), NaN = invalid"},
                   {"disparity_range", std::to_string(used.min) + " " + std::to_string(used.max)},
                   {"matcher", matcher_algo_name(options.algo)}};
  raster::export_geotiff(*disparity, outputs.disparity, tiff);
  if (right_disparity) {
    tiff.metadata[0].second = "D = x_left - x_right (right = reference), NaN = invalid";
    raster::export_geotiff(*right_disparity, outputs.right_disparity, tiff);
  }
  if (!outputs.quicklook.empty()) {
    raster::QuicklookOptions q;
    q.colormap = raster::Colormap::Turbo;
    q.low_value = used.min;
    q.high_value = used.max;
    q.source_name = outputs.disparity.string();
    raster::write_quicklook(*disparity, outputs.quicklook, q);
  }
  return s;
}

std::string range_source_name(RangeSource s) {
  switch (s) {
    case RangeSource::Matches: return "matches";
    case RangeSource::Rpc: return "rpc";
    case RangeSource::Coarse: return "coarse";
  }
  return "?";
}

RangeSource parse_range_source(const std::string& name) {
  if (name == "matches") return RangeSource::Matches;
  if (name == "rpc") return RangeSource::Rpc;
  if (name == "coarse") return RangeSource::Coarse;
  fail_input("unknown disparity range source '", name, "': allowed are matches, rpc, coarse");
}

void PlanRangeOptions::validate() const {
  if (cell < 8) fail_input("plan range option cell = ", cell, ": must be >= 8 pixels");
  if (!(footprint_margin_px >= 0 && footprint_margin_px <= 1000))
    fail_input("plan range option footprint_margin_px = ", footprint_margin_px, ": must lie in [0, 1000] pixels");
}

namespace {

// One plan tile as the grid needs it: its core's outline in the rectified
// frame (a convex quadrilateral, corners in order) and its range.
struct RangeFootprint {
  std::array<std::array<double, 2>, 4> quad;
  double min = 0, max = 0;
};

std::array<std::array<double, 2>, 4> core_quad(const Rect& core, const Eigen::Matrix3d& H1) {
  // The outline of the core's pixels (pixel centres at integers, so the
  // pixel area reaches half a pixel beyond them).
  const double x0 = double(core.x) - 0.5, y0 = double(core.y) - 0.5;
  const double x1 = double(core.right()) - 0.5, y1 = double(core.bottom()) - 0.5;
  const std::array<std::array<double, 2>, 4> c{{{x0, y0}, {x1, y0}, {x1, y1}, {x0, y1}}};
  std::array<std::array<double, 2>, 4> q{};
  for (std::size_t i = 0; i < 4; ++i) {
    const Eigen::Vector3d h = H1 * Eigen::Vector3d(c[i][0], c[i][1], 1.0);
    q[i] = {h.x() / h.z(), h.y() / h.z()};
  }
  return q;
}

// Separating-axis test of a convex quad against an axis-aligned box
// [bx0, bx1] x [by0, by1]: they meet unless one of the box's axes or one of
// the quad's edge normals separates them. Touching along an edge is not
// meeting (abutting tiles and cells share no pixel).
bool quad_meets_box(const std::array<std::array<double, 2>, 4>& q, double bx0, double by0, double bx1, double by1) {
  double qx0 = q[0][0], qx1 = qx0, qy0 = q[0][1], qy1 = qy0;
  for (const auto& p : q) {
    qx0 = std::min(qx0, p[0]);
    qx1 = std::max(qx1, p[0]);
    qy0 = std::min(qy0, p[1]);
    qy1 = std::max(qy1, p[1]);
  }
  if (qx1 <= bx0 || qx0 >= bx1 || qy1 <= by0 || qy0 >= by1) return false;
  const std::array<std::array<double, 2>, 4> box{{{bx0, by0}, {bx1, by0}, {bx1, by1}, {bx0, by1}}};
  for (std::size_t i = 0; i < 4; ++i) {
    const auto& a = q[i];
    const auto& b = q[(i + 1) % 4];
    const double nx = -(b[1] - a[1]), ny = b[0] - a[0];
    double q_lo = std::numeric_limits<double>::infinity(), q_hi = -q_lo, b_lo = q_lo, b_hi = -q_lo;
    for (const auto& p : q) {
      const double v = nx * p[0] + ny * p[1];
      q_lo = std::min(q_lo, v);
      q_hi = std::max(q_hi, v);
    }
    for (const auto& p : box) {
      const double v = nx * p[0] + ny * p[1];
      b_lo = std::min(b_lo, v);
      b_hi = std::max(b_hi, v);
    }
    if (q_hi <= b_lo || b_hi <= q_lo) return false;
  }
  return true;
}

DisparityRangeGrid paint_ranges(i64 width, i64 height, const std::vector<RangeFootprint>& tiles,
                                const PlanRangeOptions& options, const std::string& what) {
  if (width <= 0 || height <= 0)
    fail_input(what, ": the rectified frame is ", width, " x ", height, " pixels; it must be non-empty");
  DisparityRangeGrid grid(width, height, options.cell);
  const double m = options.footprint_margin_px, cs = double(options.cell);
  for (const auto& t : tiles) {
    if (!(std::isfinite(t.min) && std::isfinite(t.max) && t.min <= t.max)) continue;  // no information
    const DisparityRange r = DisparityRange::covering(t.min, t.max);
    double qx0 = t.quad[0][0], qx1 = qx0, qy0 = t.quad[0][1], qy1 = qy0;
    for (const auto& p : t.quad) {
      qx0 = std::min(qx0, p[0]);
      qx1 = std::max(qx1, p[0]);
      qy0 = std::min(qy0, p[1]);
      qy1 = std::max(qy1, p[1]);
    }
    if (!(std::isfinite(qx0) && std::isfinite(qx1) && std::isfinite(qy0) && std::isfinite(qy1))) continue;
    // Cell (c, r) covers the continuous area [c cs - 0.5, (c + 1) cs - 0.5].
    auto first = [&](double v, i64 n) { return std::clamp<i64>(static_cast<i64>(std::floor((v + 0.5) / cs)), 0, n - 1); };
    const i64 c0 = first(qx0 - m, grid.cols()), c1 = first(qx1 + m, grid.cols());
    const i64 r0 = first(qy0 - m, grid.rows()), r1 = first(qy1 + m, grid.rows());
    for (i64 row = r0; row <= r1; ++row)
      for (i64 col = c0; col <= c1; ++col) {
        const double bx0 = double(col) * cs - 0.5 - m, by0 = double(row) * cs - 0.5 - m;
        if (quad_meets_box(t.quad, bx0, by0, bx0 + cs + 2 * m, by0 + cs + 2 * m)) grid.include(col, row, r);
      }
  }
  if (grid.known_cells() == 0)
    fail_input(what, ": no tile of the plan has a finite disparity range inside the rectified frame");
  if (options.fill_unknown) grid.fill_unknown_from_nearest();
  return grid;
}

}  // namespace

DisparityRangeGrid plan_disparity_ranges(const RectificationPlan& plan, const PlanRangeOptions& options) {
  options.validate();
  std::vector<RangeFootprint> tiles;
  for (const auto& t : plan.tiles) {
    RangeFootprint f;
    f.quad = core_quad(t.core, t.H1);
    const bool rpc = options.source == RangeSource::Rpc;
    f.min = rpc ? t.rpc_disparity_min : t.disparity_min;
    f.max = rpc ? t.rpc_disparity_max : t.disparity_max;
    tiles.push_back(f);
  }
  return paint_ranges(plan.width, plan.height, tiles, options, "disparity ranges from the rectification plan");
}

DisparityRangeGrid read_plan_disparity_ranges(const std::filesystem::path& path, const PlanRangeOptions& options) {
  options.validate();
  const std::string file = path.string();
  std::ifstream in(path);
  if (!in) fail_input(file, ": cannot open the rectification plan (tiles.json written by tessera rectify)");
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    fail_input(file, ": not valid JSON (", printable(e.what(), 200), ")");
  }
  // Each access names the key and the tile, so a broken manifest says where.
  auto number = [&](const nlohmann::json& v, const std::string& where) -> double {
    if (!v.is_number()) fail_input(file, ": ", where, " must be a number, got ", v.dump());
    return v.get<double>();
  };
  auto field = [&](const nlohmann::json& obj, const char* key, const std::string& where) -> const nlohmann::json& {
    if (!obj.is_object() || !obj.contains(key)) fail_input(file, ": ", where, " has no \"", key, "\"");
    return obj.at(key);
  };
  // null (NaN written by the JSON library) means no information.
  auto min_max = [&](const nlohmann::json& v, const std::string& where) -> std::array<double, 2> {
    if (!v.is_array() || v.size() != 2) fail_input(file, ": ", where, " must be [min, max], got ", v.dump());
    const double nan = std::numeric_limits<double>::quiet_NaN();
    return {v[0].is_null() ? nan : number(v[0], where + "[0]"), v[1].is_null() ? nan : number(v[1], where + "[1]")};
  };
  if (!j.is_object()) fail_input(file, ": expected a JSON object (the tiles.json manifest)");
  const i64 width = static_cast<i64>(number(field(j, "rectified_width", "the manifest"), "rectified_width"));
  const i64 height = static_cast<i64>(number(field(j, "rectified_height", "the manifest"), "rectified_height"));
  const nlohmann::json& tiles_json = field(j, "tiles", "the manifest");
  if (!tiles_json.is_array() || tiles_json.empty()) fail_input(file, ": \"tiles\" must be a non-empty array");
  std::vector<RangeFootprint> tiles;
  const char* key = options.source == RangeSource::Rpc ? "rpc_disparity_range" : "disparity_range";
  for (std::size_t i = 0; i < tiles_json.size(); ++i) {
    const nlohmann::json& t = tiles_json[i];
    const std::string where = "tile " + std::to_string(i);
    const nlohmann::json& core = field(t, "core", where);
    const Rect r{static_cast<i64>(number(field(core, "x", where + " core"), where + " core.x")),
                 static_cast<i64>(number(field(core, "y", where + " core"), where + " core.y")),
                 static_cast<i64>(number(field(core, "width", where + " core"), where + " core.width")),
                 static_cast<i64>(number(field(core, "height", where + " core"), where + " core.height"))};
    if (r.empty()) fail_input(file, ": ", where, " has an empty core ", to_string(r));
    const nlohmann::json& h = field(t, "H1", where);
    if (!h.is_array() || h.size() != 3) fail_input(file, ": ", where, " H1 must be a 3 x 3 array of rows");
    Eigen::Matrix3d H1;
    for (int row = 0; row < 3; ++row) {
      if (!h[row].is_array() || h[row].size() != 3) fail_input(file, ": ", where, " H1 must be a 3 x 3 array of rows");
      for (int col = 0; col < 3; ++col) H1(row, col) = number(h[row][col], where + " H1");
    }
    RangeFootprint f;
    f.quad = core_quad(r, H1);
    const auto range = min_max(field(t, key, where), where + " " + key);
    f.min = range[0];
    f.max = range[1];
    tiles.push_back(f);
  }
  return paint_ranges(width, height, tiles, options, file);
}

}  // namespace tessera::stereo
