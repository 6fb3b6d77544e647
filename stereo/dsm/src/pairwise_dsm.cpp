#include "tessera/stereo/pairwise_dsm.hpp"

#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <cmath>
#include <limits>
#include <numeric>
#include <sstream>

#include "tessera/core/atomic_file.hpp"
#include "tessera/core/error.hpp"
#include "tessera/core/reduce.hpp"
#include "tessera/core/timer.hpp"
#include "tessera/geometry/triangulation.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "tessera/stereo/dsm_files.hpp"
#include "tessera/stereo/dsm_holes.hpp"
#include "tessera/stereo/dsm_steps.hpp"

namespace tessera::stereo {

namespace fs = std::filesystem;
using geometry::DsmGrid;
using namespace dsm_steps;

CellStatistic parse_cell_statistic(const std::string& name) {
  if (name == "median") return CellStatistic::Median;
  if (name == "max") return CellStatistic::Max;
  fail_input("cell statistic '", name, "': expected median or max");
}

const char* to_string(CellStatistic s) { return s == CellStatistic::Median ? "median" : "max"; }

void PairwiseDsmOptions::validate() const {
  if (!(gsd_m >= 0) || !std::isfinite(gsd_m)) fail_input("pairwise DSM option gsd_m = ", gsd_m, ": must be >= 0 (0 = the images' ground sample)");
  if (grid && (grid->width < 1 || grid->height < 1 || !(grid->dx > 0) || !(grid->dy < 0)))
    fail_input("pairwise DSM option grid: must be north-up with at least one cell");
  if (std::isnan(max_residual_px)) fail_input("pairwise DSM option max_residual_px is NaN");
  if (!(height_margin_m >= 0) || !std::isfinite(height_margin_m))
    fail_input("pairwise DSM option height_margin_m = ", height_margin_m, ": must be finite and >= 0");
  if (mask && !mask_grid) fail_input("pairwise DSM option mask: needs mask_grid (the mask's UTM grid)");
  if (fill_holes_cells < 0 || fill_holes_cells > 100000)
    fail_input("pairwise DSM option fill_holes_cells = ", fill_holes_cells, ": must lie in [0, 100000] (0 = no filling)");
  if (!(triangulation_tolerance_m > 0) || !(triangulation_tolerance_m <= 0.01))
    fail_input("pairwise DSM option triangulation_tolerance_m = ", triangulation_tolerance_m, ": must lie in (0, 0.01] m");
  stream.validate();
}

double reference_gsd(const RectifiedPair& pair) {
  const PairImage& r = pair.reference;
  const double cx = 0.5 * static_cast<double>(r.width - 1), cy = 0.5 * static_cast<double>(r.height - 1);
  const double h = 0.5 * (pair.height_min + pair.height_max);
  const geometry::Localization c = geometry::localize(r.rpc, cx, cy, h), a = geometry::localize(r.rpc, cx + 1, cy, h),
                               b = geometry::localize(r.rpc, cx, cy + 1, h);
  if (!c.ok() || !a.ok() || !b.ok())
    fail_input(pair.dir.string(), ": the reference RPC cannot be inverted at the image centre (no ground sample)");
  const geometry::UtmProjection utm(geometry::utm_zone_for(c.lon, c.lat));
  const Eigen::Vector2d pc = utm.to_grid(c.lon, c.lat), pa = utm.to_grid(a.lon, a.lat) - pc,
                        pb = utm.to_grid(b.lon, b.lat) - pc;
  const double area = std::abs(pa.x() * pb.y() - pa.y() * pb.x());
  return std::max(0.01, std::round(std::sqrt(area) * 100.0) / 100.0);
}

DsmGrid default_pair_grid(const RectifiedPair& pair, double gsd_m) {
  const double cell = gsd_m > 0 ? gsd_m : reference_gsd(pair);
  const PairImage& r = pair.reference;
  const geometry::Localization centre = geometry::localize(r.rpc, 0.5 * static_cast<double>(r.width - 1),
                                                           0.5 * static_cast<double>(r.height - 1),
                                                           0.5 * (pair.height_min + pair.height_max));
  if (!centre.ok()) fail_input(pair.dir.string(), ": the reference RPC cannot be inverted at the image centre");
  const geometry::UtmZone zone = geometry::utm_zone_for(centre.lon, centre.lat);
  const geometry::UtmProjection utm(zone);
  const FootprintBox a = image_footprint(r, pair.height_min, pair.height_max, utm, pair.dir.string() + " (reference)");
  const FootprintBox b = image_footprint(pair.secondary, pair.height_min, pair.height_max, utm,
                                         pair.dir.string() + " (secondary)");
  const double e0 = std::max(a.e_min, b.e_min), e1 = std::min(a.e_max, b.e_max);
  const double n0 = std::max(a.n_min, b.n_min), n1 = std::min(a.n_max, b.n_max);
  if (!(e0 < e1 && n0 < n1)) fail_input(pair.dir.string(), ": the two images' footprints do not overlap");
  return DsmGrid::covering(zone, e0, e1, n0, n1, cell);
}

std::string PairwiseDsmSummary::brief() const {
  std::ostringstream s;
  s << "pairwise DSM " << grid.width << " x " << grid.height << " cells of " << grid.dx << " m: " << points
    << " points of " << disparities << " disparities (dropped: residual " << dropped_residual << ", height "
    << dropped_height << ", mask " << dropped_mask << ", outside or failed " << outside_or_failed
    << "); filled " << filled_cells << " cells in " << filled_holes << " holes; residual median " << residual_median_px << " px, threshold " << residual_threshold_px
    << " px; completeness " << 100.0 * completeness << " %; " << seconds << " s";
  return s.str();
}

nlohmann::json PairwiseDsmSummary::to_json() const {
  auto finite_or_null = [](double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); };
  return {{"grid", {{"utm_epsg", grid.zone.epsg()}, {"width", grid.width}, {"height", grid.height},
                    {"cell_m", grid.dx}, {"geotransform", grid.geotransform()}}},
          {"disparities", disparities},
          {"points", points},
          {"triangulations", triangulations},
          {"dropped", {{"residual", dropped_residual}, {"height", dropped_height}, {"mask", dropped_mask},
                       {"outside_grid_or_failed", outside_or_failed}}},
          {"residual_px", {{"threshold", finite_or_null(residual_threshold_px)}, {"median", residual_median_px},
                           {"nmad", residual_nmad_px}, {"p95", residual_p95_px},
                           {"histogram_edges", residual_histogram_edges}, {"histogram", residual_histogram}}},
          {"cells", cells},
          {"valid_cells", valid_cells},
          {"filled", {{"holes", filled_holes}, {"cells", filled_cells}}},
          {"completeness", completeness},
          {"height_range_m", {finite_or_null(height_min), finite_or_null(height_max)}},
          {"residual_pass", residual_stream.brief()},
          {"dsm_pass", dsm_stream.brief()},
          {"tile_size", {dsm_stream.tile_width, dsm_stream.tile_height}},
          {"fit", dsm_stream.fit},
          {"seconds", seconds}};
}

namespace {

// The tiles' point files of `dir`, in tile order, as one binary PLY at
// `out` (published atomically); the folder is removed.
void write_points_ply(const fs::path& dir, i64 tiles, i64 points, const fs::path& out) {
  AtomicFile file(out);
  {
    std::FILE* f = std::fopen(file.temporary().c_str(), "wb");
    if (!f) fail_input(out.string(), ": cannot write (", std::strerror(errno), ")");
    const std::string header = "ply\nformat binary_little_endian 1.0\ncomment tessera pairwise DSM points: UTM easting, "
                               "northing (m), height (m above WGS84), ray residual (px)\nelement vertex " +
                               std::to_string(points) +
                               "\nproperty double x\nproperty double y\nproperty float z\nproperty float residual\nend_header\n";
    bool ok = std::fwrite(header.data(), 1, header.size(), f) == header.size();
    std::vector<char> buffer(1 << 20);
    for (i64 t = 0; t < tiles && ok; ++t) {
      const fs::path part = dir / (std::to_string(t) + ".bin");
      std::FILE* in = std::fopen(part.c_str(), "rb");
      if (!in) continue;  // a tile without points
      for (std::size_t n; (n = std::fread(buffer.data(), 1, buffer.size(), in)) > 0;) ok = ok && std::fwrite(buffer.data(), 1, n, f) == n;
      std::fclose(in);
    }
    if (std::fclose(f) != 0) ok = false;
    if (!ok) fail_input(out.string(), ": writing the points failed (", std::strerror(errno), ")");
  }
  file.publish();
  std::error_code ec;
  fs::remove_all(dir, ec);
}

PairwiseDsmSummary pairwise_dsm_exporting(const RectifiedPair& pair, const RasterSource& disparity, ChipFile& heights,
                                          ChipFile* counts, const PairwiseDsmOptions& options, const fs::path* point_dir) {
  options.validate();
  const Stopwatch watch;
  const RasterInfo di = disparity.info();
  if (di.width != pair.width || di.height != pair.height)
    fail_input(disparity.describe(), ": the disparity is ", di.width, " x ", di.height, " pixels but the rectified frame of ",
               pair.dir.string(), " is ", pair.width, " x ", pair.height);
  PairwiseDsmSummary s;
  s.grid = options.grid ? *options.grid : default_pair_grid(pair, options.gsd_m);
  if (options.mask_grid && !(options.mask_grid->zone == s.grid.zone))
    fail_input("pairwise DSM mask: its UTM zone ", options.mask_grid->zone.name(), " is not the DSM grid's ",
               s.grid.zone.name());
  const RasterInfo hi = heights.info();
  TESSERA_ASSERT(hi.width == s.grid.width && hi.height == s.grid.height && hi.type == PixelType::F32,
                 "pairwise_dsm: the heights chip must be float32 of the grid's size");
  if (counts)
    TESSERA_ASSERT(counts->info().width == s.grid.width && counts->info().height == s.grid.height &&
                       counts->info().type == PixelType::U16,
                   "pairwise_dsm: the counts chip must be uint16 of the grid's size");

  const auto ref_map = raster::open_raster(pair.ref_map());
  const auto sec_map = raster::open_raster(pair.sec_map());
  for (const RasterSource* m : {ref_map.get(), sec_map.get()}) {
    const RasterInfo mi = m->info();
    if (mi.width != pair.width || mi.height != pair.height || mi.bands != 2)
      fail_input(m->describe(), ": expected a 2-band map of the rectified frame (", pair.width, " x ", pair.height,
                 "), found ", mi.bands, " band(s) of ", mi.width, " x ", mi.height);
  }

  StreamOptions reduce_options = options.stream;
  reduce_options.progress = nullptr;
  const ValueRange drange = raster_range(disparity, 0, reduce_options);
  s.disparities = drange.count;
  PairGeometry geo = pair_geometry(pair, s.grid, drange, options);

  const ResidualPass residuals = residual_distribution(geo, disparity, *ref_map, *sec_map, reduce_options);
  s.residual_stream = residuals.stream;
  s.residual_median_px = residuals.median;
  s.residual_nmad_px = residuals.nmad;
  s.residual_p95_px = residuals.p95;
  s.residual_histogram_edges = residuals.edges;
  s.residual_histogram = residuals.counts;
  geo.max_residual_px = options.max_residual_px > 0   ? options.max_residual_px
                        : options.max_residual_px < 0 ? std::numeric_limits<double>::infinity()
                                                      : automatic_residual_threshold(residuals);
  s.residual_threshold_px = geo.max_residual_px;

  const auto gathered = gather_dsm(geo, disparity, *ref_map, *sec_map, options, heights, counts, point_dir);
  s.dsm_stream = gathered.stream;
  s.points = gathered.summary.kept;
  s.dropped_residual = gathered.summary.dropped_residual;
  s.dropped_height = gathered.summary.dropped_height;
  s.dropped_mask = gathered.summary.dropped_mask;
  s.triangulations = gathered.summary.triangulated;
  s.outside_or_failed = s.disparities - s.points - s.dropped_residual - s.dropped_height - s.dropped_mask;
  s.cells = s.grid.width * s.grid.height;
  s.valid_cells = gathered.summary.heights.count;
  s.completeness = s.cells ? static_cast<double>(s.valid_cells) / static_cast<double>(s.cells) : 0.0;
  s.height_min = gathered.summary.heights.empty() ? std::numeric_limits<double>::quiet_NaN() : gathered.summary.heights.min;
  s.height_max = gathered.summary.heights.empty() ? std::numeric_limits<double>::quiet_NaN() : gathered.summary.heights.max;
  s.seconds = watch.seconds();
  return s;
}

}  // namespace

PairwiseDsmSummary pairwise_dsm(const RectifiedPair& pair, const RasterSource& disparity, ChipFile& heights,
                                ChipFile* counts, const PairwiseDsmOptions& options) {
  return pairwise_dsm_exporting(pair, disparity, heights, counts, options, nullptr);
}

PairwiseDsmSummary write_pairwise_dsm(const RectifiedPair& pair, const fs::path& disparity_path, const fs::path& out,
                                      const fs::path& count_out, const PairwiseDsmOptions& options) {
  options.validate();
  const auto disparity = raster::open_raster(disparity_path);
  const DsmGrid grid = options.grid ? *options.grid : default_pair_grid(pair, options.gsd_m);
  PairwiseDsmOptions o = options;
  o.grid = grid;
  using dsm_files::scratch_chip;
  auto heights = scratch_chip(out, "heights", grid, PixelType::F32);
  std::unique_ptr<ChipFile> counts = count_out.empty() ? nullptr : scratch_chip(out, "counts", grid, PixelType::U16);
  const fs::path dir = out.has_parent_path() ? out.parent_path() : fs::path(".");
  std::optional<fs::path> point_dir;
  if (!options.points_ply.empty()) {
    point_dir = dir / (out.filename().string() + ".points-" + std::to_string(::getpid()));
    fs::remove_all(*point_dir);
    fs::create_directories(*point_dir);
  }
  PairwiseDsmSummary s = pairwise_dsm_exporting(pair, *disparity, *heights, counts.get(), o, point_dir ? &*point_dir : nullptr);
  if (point_dir) write_points_ply(*point_dir, s.dsm_stream.tiles, s.points, options.points_ply);
  if (options.fill_holes_cells > 0) {
    auto filled = scratch_chip(out, "filled", grid, PixelType::F32);
    StreamOptions so = options.stream;
    so.extent = grid.extent();
    const HoleFillSummary f = fill_small_holes(*heights, *filled, options.fill_holes_cells, so);
    s.filled_holes = f.holes;
    s.filled_cells = f.cells;
    s.valid_cells += f.cells;
    s.completeness = static_cast<double>(s.valid_cells) / static_cast<double>(s.cells);
    heights = std::move(filled);
  }

  const int threads = options.stream.resolved_threads();
  dsm_files::export_on_grid(*heights, grid, out,
                            {{"height_convention", "metres above the WGS84 ellipsoid, NaN = no point"},
                             {"cell_statistic", to_string(options.statistic)},
                             {"rectified_pair", pair.dir.string()}},
                            std::numeric_limits<double>::quiet_NaN(), threads, options.cog);
  if (counts)
    dsm_files::export_on_grid(*counts, grid, count_out, {{"count_convention", "kept points per cell (saturating at 65535)"}},
                              std::nullopt, threads, options.cog);
  dsm_files::write_summary(out, s.to_json());
  return s;
}

}  // namespace tessera::stereo
