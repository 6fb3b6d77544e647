// Per-cell disparity ranges from a coarse matching pass.
#include "tessera/stereo/coarse_ranges.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <vector>

#include "tessera/core/chip_file.hpp"
#include "tessera/core/error.hpp"
#include "tessera/core/timer.hpp"
#include "tessera/raster/downsample.hpp"

namespace tessera::stereo {

void CoarseRangeOptions::validate() const {
  if (factor < 2 || factor > 16) fail_input("coarse range option factor = ", factor, ": must lie in 2..16");
  if (cell < 2 * factor || cell % factor != 0)
    fail_input("coarse range option cell = ", cell, ": must be a multiple of factor = ", factor, " and >= ",
               2 * factor, " pixels");
  if (halo < 0 || halo > cell) fail_input("coarse range option halo = ", halo, ": must lie in 0..cell = ", cell);
  if (!(trim >= 0 && trim <= 0.25)) fail_input("coarse range option trim = ", trim, ": must lie in [0, 0.25]");
  if (!(min_valid > 0 && min_valid <= 1))
    fail_input("coarse range option min_valid = ", min_valid, ": must lie in (0, 1]");
  if (margin < 0 || margin > 500) fail_input("coarse range option margin = ", margin, ": must lie in 0..500");
}

std::string CoarseRangeSummary::brief() const {
  std::ostringstream o;
  o << "coarse ranges 1/" << factor << " (" << coarse_width << "x" << coarse_height << ", searched [" << searched.min
    << ", " << searched.max << "]): " << cells << " cells, " << measured << " measured (mean width "
    << mean_cell_width << "), " << fallback << " fallback, " << no_image << " without image; " << seconds << " s";
  return o.str();
}

namespace {

i64 floor_div(i64 a, i64 b) { return a >= 0 ? a / b : -((-a + b - 1) / b); }
i64 ceil_div(i64 a, i64 b) { return -floor_div(-a, b); }

// What the coarse disparities say about one cell (coarse units).
struct CellMeasure {
  enum Kind { Measured, Short, NoImage };
  i64 col = 0, row = 0;
  Kind kind = NoImage;
  float lo = 0, hi = 0;  // trimmed extremes (Measured)
};
struct CellMeasures {
  std::vector<CellMeasure> cells;
  void operator+=(const CellMeasures& o) { cells.insert(cells.end(), o.cells.begin(), o.cells.end()); }
};

// Streams over the coarse frame in tiles of whole cells: each tile measures
// the cells it owns (input 0: coarse disparity over the core grown by the
// halo; input 1: the coarse left over the core).
CellMeasures measure_cells(const RasterSource& disparity, const RasterSource& left, i64 cell_c, i64 halo_c,
                           const CoarseRangeOptions& options, const StreamOptions& stream_options) {
  const Rect extent = disparity.info().extent();
  const Kernel<CellMeasures> kernel{
      // Tiles are whole cells: the engine must not change their size.
      .spec = {.name = "coarse_cell_ranges",
               .halo = halo_c,
               .inputs = {{.name = "disparity", .window = Window::Clipped},
                          {.name = "left", .halo = 0, .window = Window::Clipped}},
               .min_tile = 0},
      .run =
          [cell_c, halo_c, extent, options](const auto& ctx, const TileInputs& in, const TileOutputs&) {
            const View<const float> disp = in.get<float>(0), left = in.get<float>(1);
            const Rect& core = ctx.tile.core;
            CellMeasures out;
            std::vector<float> values;
            for (i64 y0 = core.y; y0 < core.bottom(); y0 += cell_c)
              for (i64 x0 = core.x; x0 < core.right(); x0 += cell_c) {
                const Rect c = Rect{x0, y0, cell_c, cell_c}.intersect(extent);
                CellMeasure m;
                m.col = x0 / cell_c;
                m.row = y0 / cell_c;
                i64 image = 0, valid = 0;
                for (i64 y = c.y; y < c.bottom(); ++y)
                  for (i64 x = c.x; x < c.right(); ++x) {
                    image += std::isfinite(left(x, y));
                    valid += std::isfinite(disp(x, y));
                  }
                if (image == 0) {
                  out.cells.push_back(m);
                  continue;
                }
                if (double(valid) < options.min_valid * double(image)) {
                  m.kind = CellMeasure::Short;
                  out.cells.push_back(m);
                  continue;
                }
                values.clear();
                const Rect grown = c.expanded(halo_c).intersect(disp.rect());
                for (i64 y = grown.y; y < grown.bottom(); ++y)
                  for (i64 x = grown.x; x < grown.right(); ++x)
                    if (const float d = disp(x, y); std::isfinite(d)) values.push_back(d);
                std::sort(values.begin(), values.end());
                const auto n = static_cast<i64>(values.size());
                const i64 k = std::min<i64>(static_cast<i64>(std::floor(options.trim * double(n))), (n - 1) / 2);
                m.kind = CellMeasure::Measured;
                m.lo = values[static_cast<std::size_t>(k)];
                m.hi = values[static_cast<std::size_t>(n - 1 - k)];
                out.cells.push_back(m);
              }
            return out;
          }};
  StreamOptions so = stream_options;
  so.extent = extent;
  so.tile_width = so.tile_height = cell_c * std::max<i64>(1, 512 / cell_c);
  so.progress = nullptr;
  return stream(kernel, {&disparity, &left}, {}, so).summary;
}

std::unique_ptr<ChipFile> coarse_chip(const std::filesystem::path& beside, const std::string& tag, const Rect& size,
                                      const StreamOptions& so) {
  ChipInfo info;
  info.width = size.width;
  info.height = size.height;
  info.type = PixelType::F32;
  info.block_width = info.block_height = std::clamp<i64>(so.tile_width, 16, 512);
  return ChipFile::create_scratch(beside, tag, info);
}

}  // namespace

DisparityRangeGrid coarse_disparity_ranges(const RasterSource& left, const RasterSource& right,
                                           const MatcherOptions& matcher, const CoarseRangeOptions& options,
                                           const StreamOptions& stream_options,
                                           const std::filesystem::path& scratch_beside, CoarseRangeSummary* summary) {
  const Stopwatch watch;
  options.validate();
  matcher.validate();
  if (scratch_beside.empty()) fail_input("coarse ranges: no path to put the coarse scratch chips beside");
  const RasterInfo li = left.info(), ri = right.info();
  if (li.height != ri.height)
    fail_input("coarse ranges: the left (", left.describe(), ", ", li.width, " x ", li.height, ") and right (",
               right.describe(), ", ", ri.width, " x ", ri.height, ") rasters must have the same number of rows");
  if (matcher.ranges.is_set() && (matcher.ranges.width() != li.width || matcher.ranges.height() != li.height))
    fail_input("coarse ranges: the fallback range grid covers ", matcher.ranges.width(), " x ",
               matcher.ranges.height(), " pixels, the left raster ", left.describe(), " is ", li.width, " x ",
               li.height);
  const i64 f = options.factor;
  const Rect lc = raster::downsampled_size(li.width, li.height, f), rc = raster::downsampled_size(ri.width, ri.height, f);

  StreamOptions so = stream_options;
  so.progress = nullptr;
  const auto left_c = coarse_chip(scratch_beside, "coarse-left", lc, so);
  const auto right_c = coarse_chip(scratch_beside, "coarse-right", rc, so);
  const auto disp_c = coarse_chip(scratch_beside, "coarse-disparity", lc, so);
  raster::box_downsample(left, 0, *left_c, f, so);
  raster::box_downsample(right, 0, *right_c, f, so);

  // The fine pass's matcher on the coarse pair, over the search range scaled
  // down and widened by a coarse pixel (rounding, sub-pixel winners).
  MatcherOptions co = matcher;
  co.ranges = DisparityRangeGrid{};
  co.right_disparity = false;
  co.dmin = static_cast<int>(floor_div(matcher.dmin, f) - 1);
  co.dmax = static_cast<int>(ceil_div(matcher.dmax, f) + 1);
  // The nested ranges back to their defaults: a nested range equal to the
  // fine one would no longer equal the coarse one (MatcherOptions::validate).
  for (SgmOptions* nested : {&co.sgm, &co.mgm}) nested->dmin = SgmOptions{}.dmin, nested->dmax = SgmOptions{}.dmax;
  co.opencv.dmin = OpenCvSgbmOptions{}.dmin, co.opencv.dmax = OpenCvSgbmOptions{}.dmax;
  const MatchSummary ms = match_rasters(*left_c, *right_c, *disp_c, nullptr, co, so);

  const i64 cell_c = options.cell / f, halo_c = (options.halo + f - 1) / f;
  const CellMeasures measures = measure_cells(*disp_c, *left_c, cell_c, halo_c, options, so);

  DisparityRangeGrid grid(li.width, li.height, options.cell);
  CoarseRangeSummary s;
  s.factor = f;
  s.coarse_width = lc.width;
  s.coarse_height = lc.height;
  s.searched = DisparityRange{static_cast<int>(co.dmin * f), static_cast<int>(co.dmax * f)};
  s.coarse = ms;
  s.cells = grid.cols() * grid.rows();
  double width_sum = 0;
  const DisparityRange search{matcher.dmin, matcher.dmax};
  const auto clip = [&](double v) { return std::clamp(v, double(search.min), double(search.max)); };
  // Measured cells first: the others take theirs.
  for (const CellMeasure& m : measures.cells) {
    TESSERA_ASSERT(m.col < grid.cols() && m.row < grid.rows(), "coarse cell (", m.col, ", ", m.row, ") outside ",
                   grid.cols(), " x ", grid.rows());
    if (m.kind != CellMeasure::Measured) continue;
    const DisparityRange r =
        DisparityRange::covering(clip(double(f) * m.lo - options.margin), clip(double(f) * m.hi + options.margin));
    grid.set(m.col, m.row, r);
    ++s.measured;
    width_sum += r.width();
  }
  // The nearest measured cell's range, for cells without image and short
  // cells with nothing else to go by (none when nothing was measured).
  const DisparityRangeGrid measured = grid;
  DisparityRangeGrid nearest = grid;
  nearest.fill_unknown_from_nearest();
  for (const CellMeasure& m : measures.cells) {
    if (m.kind == CellMeasure::Measured) continue;
    DisparityRange r;
    if (m.kind == CellMeasure::Short) {
      for (i64 row = std::max<i64>(0, m.row - 1); row <= std::min(grid.rows() - 1, m.row + 1); ++row)
        for (i64 col = std::max<i64>(0, m.col - 1); col <= std::min(grid.cols() - 1, m.col + 1); ++col)
          r = r.unite(measured.at(col, row));
      const Rect fine{m.col * options.cell, m.row * options.cell, options.cell, options.cell};
      if (matcher.ranges.is_set()) r = r.unite(matcher.ranges.over(fine));
      ++s.fallback;
    } else {
      ++s.no_image;
    }
    if (r.empty()) r = nearest.at(m.col, m.row);
    if (r.empty() && m.kind == CellMeasure::Short) r = search;
    grid.set(m.col, m.row, r);
  }
  // Nothing measured anywhere: the cells without image take the short ones'.
  grid.fill_unknown_from_nearest();
  s.mean_cell_width = s.measured ? width_sum / double(s.measured) : 0.0;
  s.seconds = watch.seconds();
  if (summary) *summary = s;
  return grid;
}

CoarseRangeSummary plan_match_ranges(MatcherOptions& matcher, const std::filesystem::path& tiles_json,
                                     const PlanRangeOptions& plan, const CoarseRangeOptions& coarse,
                                     const RasterSource& left, const RasterSource& right,
                                     const StreamOptions& stream_options,
                                     const std::filesystem::path& scratch_beside) {
  CoarseRangeSummary s;
  const auto use = [&matcher](DisparityRangeGrid grid) {
    const DisparityRange all = grid.overall();
    matcher.ranges = std::move(grid);
    matcher.dmin = all.min;
    matcher.dmax = all.max;
  };
  if (plan.source != RangeSource::Coarse) {
    use(read_plan_disparity_ranges(tiles_json, plan));
    return s;
  }
  coarse.validate();
  PlanRangeOptions bound = plan;
  bound.source = RangeSource::Rpc;
  const DisparityRange search = read_plan_disparity_ranges(tiles_json, bound).overall();
  use(read_plan_disparity_ranges(tiles_json, plan));  // the Matches ranges: the fallback
  matcher.dmin = search.min;
  matcher.dmax = search.max;
  use(coarse_disparity_ranges(left, right, matcher, coarse, stream_options, scratch_beside, &s));
  return s;
}

}  // namespace tessera::stereo
