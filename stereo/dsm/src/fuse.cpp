#include "tessera/stereo/fuse.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <sstream>

#include "tessera/core/atomic_file.hpp"
#include "tessera/core/error.hpp"
#include "tessera/core/kernel.hpp"
#include "tessera/core/timer.hpp"
#include "tessera/geometry/crs.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "tessera/stereo/dsm_files.hpp"
#include "tessera/stereo/dsm_steps.hpp"

namespace tessera::stereo {

namespace fs = std::filesystem;
using geometry::DsmGrid;

void FuseOptions::validate() const {
  if (min_count < 1) fail_input("fuse option min_count = ", min_count, ": must be >= 1");
  if (grid && (grid->width < 1 || grid->height < 1 || !(grid->dx > 0) || !(grid->dy < 0)))
    fail_input("fuse option grid: must be north-up with at least one cell");
  stream.validate();
}

DsmGrid union_grid(const std::vector<FuseInput>& inputs) {
  if (inputs.empty()) fail_input("fuse: no input DSMs");
  const DsmGrid& first = inputs.front().grid;
  // The union of the inputs' extents in the first input's cells (so that
  // inputs on its lattice are read as they are, not resampled).
  double i0 = std::numeric_limits<double>::infinity(), i1 = -i0, j0 = i0, j1 = -i0;
  for (const FuseInput& in : inputs) {
    if (!(in.grid.zone == first.zone))
      fail_input("fuse: the inputs are on UTM zones ", first.zone.name(), " and ", in.grid.zone.name(),
                 ": give the output grid (--like) to fuse across zones");
    const DsmGrid& g = in.grid;
    for (const double ci : {-0.5, double(g.width) - 0.5})
      for (const double cj : {-0.5, double(g.height) - 0.5}) {
        const Eigen::Vector2d c = first.cell_of(g.easting(ci), g.northing(cj));
        i0 = std::min(i0, c.x()), i1 = std::max(i1, c.x()), j0 = std::min(j0, c.y()), j1 = std::max(j1, c.y());
      }
  }
  // Cell edges are at half-integers; a thousandth of a cell absorbs rounding.
  const i64 a0 = static_cast<i64>(std::ceil(i0 + 0.5 - 1e-3)), a1 = static_cast<i64>(std::floor(i1 - 0.5 + 1e-3));
  const i64 b0 = static_cast<i64>(std::ceil(j0 + 0.5 - 1e-3)), b1 = static_cast<i64>(std::floor(j1 - 0.5 + 1e-3));
  DsmGrid g = first;
  g.e0 = first.easting(double(a0));
  g.n0 = first.northing(double(b0));
  g.width = std::max<i64>(1, a1 - a0 + 1);
  g.height = std::max<i64>(1, b1 - b0 + 1);
  return g;
}

std::string FuseSummary::brief() const {
  std::ostringstream s;
  s << "fused " << inputs << " DSMs (" << resampled_inputs << " resampled) onto " << grid.width << " x " << grid.height
    << " cells of " << grid.dx << " m: completeness " << 100.0 * completeness << " %, " << mean_count
    << " heights per valid cell, median NMAD " << median_nmad_m << " m; " << seconds << " s";
  return s.str();
}

nlohmann::json FuseSummary::to_json() const {
  return {{"grid", {{"utm_epsg", grid.zone.epsg()}, {"width", grid.width}, {"height", grid.height},
                    {"cell_m", grid.dx}, {"geotransform", grid.geotransform()}}},
          {"inputs", inputs},
          {"resampled_inputs", resampled_inputs},
          {"cells", cells},
          {"valid_cells", valid_cells},
          {"completeness", completeness},
          {"mean_count", mean_count},
          {"median_nmad_m", median_nmad_m},
          {"stream", stream.brief()},
          {"tile_size", {stream.tile_width, stream.tile_height}},
          {"fit", stream.fit},
          {"seconds", seconds}};
}

namespace {

// Where the output cells fall in one input.
struct InputMapping {
  const DsmGrid* grid = nullptr;
  bool aligned = false;      // the same cells: input cell = output cell - offset
  i64 offset_x = 0, offset_y = 0;
  bool same_zone = true;
  // The input's continuous cell coordinates of output cell (i, j).
  Eigen::Vector2d cell(const DsmGrid& out, const geometry::UtmProjection& out_utm,
                       const geometry::UtmProjection& in_utm, double i, double j) const {
    double e = out.easting(i), n = out.northing(j);
    if (!same_zone) {
      const Eigen::Vector2d ll = out_utm.to_geodetic(e, n);
      const Eigen::Vector2d en = in_utm.to_grid(ll.x(), ll.y());
      e = en.x(), n = en.y();
    }
    return grid->cell_of(e, n);
  }
};

InputMapping mapping_of(const DsmGrid& out, const DsmGrid& in) {
  InputMapping m;
  m.grid = &in;
  m.same_zone = in.zone == out.zone;
  const double ox = (in.e0 - out.e0) / out.dx, oy = (in.n0 - out.n0) / out.dy;
  const bool same_cells = std::abs(in.dx - out.dx) < 1e-9 * out.dx && std::abs(in.dy - out.dy) < 1e-9 * out.dx;
  if (m.same_zone && same_cells && std::abs(ox - std::round(ox)) < 1e-6 && std::abs(oy - std::round(oy)) < 1e-6) {
    m.aligned = true;
    // Output cell i is input cell i - offset_x (offset: where the input's
    // cell (0, 0) lies in the output).
    m.offset_x = static_cast<i64>(std::llround(ox));
    m.offset_y = static_cast<i64>(std::llround(oy));
  }
  return m;
}

constexpr double kNmadBinM = 0.01;
constexpr int kNmadBins = 1000;  // [0, 10) m, then overflow

struct FuseTileSummary {
  i64 valid = 0, heights = 0;
  std::vector<i64> nmad = std::vector<i64>(kNmadBins + 1, 0);
  void operator+=(const FuseTileSummary& o) {
    valid += o.valid, heights += o.heights;
    for (std::size_t k = 0; k < nmad.size(); ++k) nmad[k] += o.nmad[k];
  }
};

struct FuseState {
  std::vector<float> values, deviations;
};

}  // namespace

FuseSummary fuse_dsms(const std::vector<FuseInput>& inputs, ChipFile& heights, ChipFile* counts, ChipFile* nmad,
                      const FuseOptions& options) {
  options.validate();
  const Stopwatch watch;
  if (inputs.empty()) fail_input("fuse: no input DSMs");
  FuseSummary s;
  s.grid = options.grid ? *options.grid : union_grid(inputs);
  s.inputs = static_cast<int>(inputs.size());
  const DsmGrid& out = s.grid;
  std::vector<InputMapping> maps;
  std::vector<geometry::UtmProjection> zones;
  for (const FuseInput& in : inputs) {
    const RasterInfo info = in.heights->info();
    if (info.width != in.grid.width || info.height != in.grid.height)
      fail_input(in.heights->describe(), ": ", info.width, " x ", info.height, " pixels, but its grid says ", in.grid.width,
                 " x ", in.grid.height);
    maps.push_back(mapping_of(out, in.grid));
    zones.emplace_back(in.grid.zone);
    s.resampled_inputs += maps.back().aligned ? 0 : 1;
  }
  const geometry::UtmProjection out_utm(out.zone);

  KernelSpec spec{.name = "fuse_dsms", .outputs = {{.name = "heights"}}, .min_tile = 16};
  for (std::size_t k = 0; k < inputs.size(); ++k)
    spec.inputs.push_back({.name = "dsm" + std::to_string(k), .edge = EdgePolicy::Nodata, .window = Window::Planned});
  if (counts) spec.outputs.push_back({.name = "counts", .type = PixelType::U16});
  if (nmad) spec.outputs.push_back({.name = "nmad"});
  spec.worker_bytes = static_cast<i64>(2 * inputs.size() * sizeof(float));
  const int min_count = options.min_count;
  const bool with_counts = counts != nullptr, with_nmad = nmad != nullptr;

  Kernel<FuseTileSummary, FuseState> kernel{
      .spec = spec,
      .plan =
          [&](const PlanContext& ctx) {
            TilePlan p;
            const Rect& core = ctx.tile.core;
            for (std::size_t k = 0; k < maps.size(); ++k) {
              const InputMapping& m = maps[k];
              if (m.aligned) {
                p.windows.push_back(
                    Rect{core.x - m.offset_x, core.y - m.offset_y, core.width, core.height}.intersect(m.grid->extent()));
                continue;
              }
              double u0 = std::numeric_limits<double>::infinity(), u1 = -u0, v0 = u0, v1 = -u0;
              for (const double fy : {0.0, 0.5, 1.0})
                for (const double fx : {0.0, 0.5, 1.0}) {
                  const Eigen::Vector2d c = m.cell(out, out_utm, zones[k], double(core.x) + fx * double(core.width - 1),
                                                   double(core.y) + fy * double(core.height - 1));
                  u0 = std::min(u0, c.x()), u1 = std::max(u1, c.x()), v0 = std::min(v0, c.y()), v1 = std::max(v1, c.y());
                }
              const i64 x0 = static_cast<i64>(std::floor(u0)) - 1, x1 = static_cast<i64>(std::ceil(u1)) + 1;
              const i64 y0 = static_cast<i64>(std::floor(v0)) - 1, y1 = static_cast<i64>(std::ceil(v1)) + 1;
              p.windows.push_back(Rect{x0, y0, x1 - x0 + 1, y1 - y0 + 1}.intersect(m.grid->extent()));
            }
            return p;
          },
      .make_state =
          [n = inputs.size()](const WorkerContext&) {
            FuseState st;
            st.values.reserve(n);
            st.deviations.reserve(n);
            return st;
          },
      .run = [&, min_count, with_counts, with_nmad](const auto& ctx, const TileInputs& in, const TileOutputs& o) {
        FuseTileSummary sum;
        FuseState& st = ctx.state;
        const Rect& core = ctx.tile.core;
        std::vector<View<const float>> views;
        views.reserve(maps.size());
        for (std::size_t k = 0; k < maps.size(); ++k) views.push_back(in.get<float>(static_cast<int>(k)));
        const View<float> dst = o.get<float>(0);
        View<std::uint16_t> count_view;
        View<float> nmad_view;
        if (with_counts) count_view = o.get<std::uint16_t>(1);
        if (with_nmad) nmad_view = o.get<float>(with_counts ? 2 : 1);
        for (i64 y = core.y; y < core.bottom(); ++y)
          for (i64 x = core.x; x < core.right(); ++x) {
            st.values.clear();
            for (std::size_t k = 0; k < maps.size(); ++k) {
              const View<const float>& v = views[k];
              const Rect& r = v.rect();
              if (r.empty()) continue;
              const InputMapping& m = maps[k];
              if (m.aligned) {
                const i64 ix = x - m.offset_x, iy = y - m.offset_y;
                if (r.contains(ix, iy) && std::isfinite(v(ix, iy)))
                  st.values.push_back(static_cast<float>(v(ix, iy) + inputs[k].height_offset_m));
                continue;
              }
              const Eigen::Vector2d c = m.cell(out, out_utm, zones[k], double(x), double(y));
              const double fx = std::floor(c.x()), fy = std::floor(c.y());
              const i64 ix = static_cast<i64>(fx), iy = static_cast<i64>(fy);
              if (!r.contains(ix, iy) || !r.contains(ix + 1, iy + 1)) continue;
              const double a = c.x() - fx, b = c.y() - fy;
              const double h = (1 - b) * ((1 - a) * v(ix, iy) + a * v(ix + 1, iy)) +
                               b * ((1 - a) * v(ix, iy + 1) + a * v(ix + 1, iy + 1));
              if (std::isfinite(h)) st.values.push_back(static_cast<float>(h + inputs[k].height_offset_m));
            }
            const int n = static_cast<int>(st.values.size());
            float median = std::numeric_limits<float>::quiet_NaN(), spread = median;
            if (n >= min_count) {
              median = dsm_steps::cell_value(st.values, CellStatistic::Median);
              st.deviations.clear();
              for (const float h : st.values) st.deviations.push_back(std::abs(h - median));
              spread = n >= 2 ? static_cast<float>(1.4826 * dsm_steps::cell_value(st.deviations, CellStatistic::Median)) : 0.0f;
              ++sum.valid;
              sum.heights += n;
              if (n >= 2)
                ++sum.nmad[static_cast<std::size_t>(std::clamp(std::floor(spread / kNmadBinM), 0.0, double(kNmadBins)))];
            }
            dst(x, y) = median;
            if (with_counts) count_view(x, y) = static_cast<std::uint16_t>(std::min(n, 65535));
            if (with_nmad) nmad_view(x, y) = spread;
          }
        return sum;
      }};
  std::vector<const RasterSource*> sources;
  for (const FuseInput& in : inputs) sources.push_back(in.heights);
  std::vector<RasterSink*> sinks{&heights};
  if (counts) sinks.push_back(counts);
  if (nmad) sinks.push_back(nmad);
  StreamOptions so = options.stream;
  so.extent = out.extent();
  const auto r = stream(kernel, sources, sinks, so);
  s.stream = r.stream;
  s.cells = out.width * out.height;
  s.valid_cells = r.summary.valid;
  s.completeness = s.cells ? double(s.valid_cells) / double(s.cells) : 0.0;
  s.mean_count = s.valid_cells ? double(r.summary.heights) / double(s.valid_cells) : 0.0;
  i64 total = 0;
  for (const i64 c : r.summary.nmad) total += c;
  i64 seen = 0;
  for (std::size_t k = 0; k < r.summary.nmad.size() && total > 0; ++k) {
    seen += r.summary.nmad[k];
    if (2 * seen >= total) {
      s.median_nmad_m = (double(k) + 0.5) * kNmadBinM;
      break;
    }
  }
  s.seconds = watch.seconds();
  return s;
}

FuseSummary write_fused_dsm(const std::vector<fs::path>& paths, const fs::path& out, const fs::path& count_out,
                            const fs::path& nmad_out, const FuseOptions& options) {
  options.validate();
  if (paths.empty()) fail_input("fuse: no input DSMs");
  std::vector<std::unique_ptr<raster::GdalSource>> sources;
  std::vector<FuseInput> inputs;
  for (const fs::path& p : paths) {
    const DsmGrid grid = geometry::read_dsm_grid(p);
    sources.push_back(raster::GdalSource::open(p));
    if (sources.back()->info().bands != 1) fail_input(p.string(), ": a DSM must have one band, it has ", sources.back()->info().bands);
    inputs.push_back({sources.back().get(), grid});
  }
  const DsmGrid grid = options.grid ? *options.grid : union_grid(inputs);
  FuseOptions o = options;
  o.grid = grid;
  using dsm_files::scratch_chip;
  auto heights = scratch_chip(out, "heights", grid, PixelType::F32);
  std::unique_ptr<ChipFile> counts = count_out.empty() ? nullptr : scratch_chip(out, "counts", grid, PixelType::U16);
  std::unique_ptr<ChipFile> nmad = nmad_out.empty() ? nullptr : scratch_chip(out, "nmad", grid, PixelType::F32);
  const FuseSummary s = fuse_dsms(inputs, *heights, counts.get(), nmad.get(), o);
  const int threads = options.stream.resolved_threads();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  dsm_files::export_on_grid(*heights, grid, out, {{"height_convention", "median of the inputs' valid heights (m), NaN = none"}},
                            nan, threads, options.cog);
  if (nmad)
    dsm_files::export_on_grid(*nmad, grid, nmad_out,
                              {{"nmad_convention", "1.4826 x median |h - median| of the inputs' heights (m), NaN = none"}},
                              nan, threads, options.cog);
  if (counts)
    dsm_files::export_on_grid(*counts, grid, count_out, {{"count_convention", "valid input heights per cell"}}, std::nullopt,
                              threads, options.cog);
  dsm_files::write_summary(out, s.to_json());
  return s;
}

}  // namespace tessera::stereo
