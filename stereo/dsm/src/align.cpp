#include "tessera/stereo/align.hpp"

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>
#include <sstream>
#include <vector>

#include "tessera/core/atomic_file.hpp"
#include "tessera/core/error.hpp"
#include "tessera/core/timer.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "tessera/stereo/dsm_files.hpp"
#include "tessera/stereo/fuse.hpp"

namespace tessera::stereo {

namespace fs = std::filesystem;
using geometry::DsmGrid;

AlignCells parse_align_cells(const std::string& name) {
  if (name == "auto") return AlignCells::Auto;
  if (name == "all") return AlignCells::All;
  if (name == "buildings") return AlignCells::Buildings;
  fail_input("unknown alignment cells '", name, "': expected auto, all or buildings");
}

const char* to_string(AlignCells c) {
  return c == AlignCells::Auto ? "auto" : c == AlignCells::All ? "all" : "buildings";
}

void AlignOptions::validate() const {
  if (!(max_shift_m > 0) || !std::isfinite(max_shift_m)) fail_input("align option max_shift_m = ", max_shift_m, ": must be > 0");
  if (!(clip_m > 0) || !std::isfinite(clip_m)) fail_input("align option clip_m = ", clip_m, ": must be > 0");
  if (max_samples < 1000) fail_input("align option max_samples = ", max_samples, ": must be >= 1000");
  if (min_building_samples < 100)
    fail_input("align option min_building_samples = ", min_building_samples, ": must be >= 100");
  stream.validate();
  las.validate();
}

nlohmann::json DsmDifference::to_json() const {
  return {{"cells", cells}, {"median_abs_m", median_abs_m}, {"rmse_m", rmse_m}, {"nmad_m", nmad_m},
          {"within_1m", within_1m}};
}

std::string AlignSummary::brief() const {
  std::ostringstream s;
  s << "LiDAR shift dx " << dx << " m, dy " << dy << " m, dz " << dz << " m (lidar(E, N) = fused(E - dx, N - dy) + dz); "
    << "median |dh| " << before.median_abs_m << " -> " << after.median_abs_m << " m, within 1 m " << 100 * before.within_1m
    << " -> " << 100 * after.within_1m << " % over " << after.cells << " cells; dx, dy from " << cells;
  if (cells == "buildings") s << " (" << building_samples << " roof cells; all cells gave " << all_cells_dx << ", " << all_cells_dy << ")";
  s << "; " << evaluations << " evaluations, "
    << seconds << " s";
  return s.str();
}

nlohmann::json AlignSummary::to_json() const {
  return {{"shift_m", {{"dx", dx}, {"dy", dy}, {"dz", dz}}},
          {"convention", "lidar(E, N) = fused(E - dx, N - dy) + dz; aligned(E, N) = lidar(E + dx, N + dy) - dz"},
          {"cost_m", cost_m},
          {"decimation", decimation},
          {"levels", levels},
          {"evaluations", evaluations},
          {"cells", cells},
          {"building_samples", building_samples},
          {"all_cells_shift_m", {{"dx", all_cells_dx}, {"dy", all_cells_dy}}},
          {"before", before.to_json()},
          {"after", after.to_json()},
          {"seconds", seconds}};
}

namespace {

// A DSM held for the search: `h` on `grid`, which is `lattice` (the DSM's
// cells, decimated) sampled at every stride-th cell in both directions. The
// LiDAR is held whole (stride 1: it is interpolated anywhere); the fused DSM
// only at the cells the cost is evaluated on.
struct Level {
  Image<float> h;
  DsmGrid grid;
  DsmGrid lattice;
};

// `grid` decimated by block means of f x f cells.
DsmGrid decimated(const DsmGrid& grid, i64 f) {
  DsmGrid out = grid;
  out.width = (grid.width + f - 1) / f;
  out.height = (grid.height + f - 1) / f;
  out.dx = grid.dx * double(f);
  out.dy = grid.dy * double(f);
  out.e0 = grid.e0 + 0.5 * double(f - 1) * grid.dx;
  out.n0 = grid.n0 + 0.5 * double(f - 1) * grid.dy;
  return out;
}

// Band 0 of `source`, decimated by block means of valid cells (factor f),
// kept at every stride-th decimated cell; read a band of f rows at a time,
// only the bands that are kept.
Level load(const RasterSource& source, const DsmGrid& grid, i64 f, i64 stride) {
  const RasterInfo info = source.info();
  if (info.type != PixelType::F32)
    fail_input(source.describe(), ": align reads float32 heights; this raster is ", pixel_type_name(info.type),
               " (convert it, e.g. tessera convert ... or gdal_translate -ot Float32)");
  Level out;
  out.lattice = decimated(grid, f);
  out.grid = out.lattice;
  out.grid.width = (out.lattice.width + stride - 1) / stride;
  out.grid.height = (out.lattice.height + stride - 1) / stride;
  out.grid.dx = out.lattice.dx * double(stride);
  out.grid.dy = out.lattice.dy * double(stride);
  out.h = Image<float>(out.grid.width, out.grid.height);
  for (i64 sy = 0; sy < out.grid.height; ++sy) {
    const i64 y0 = sy * stride * f, rows = std::min(f, grid.height - y0);
    const Rect window{0, y0, grid.width, rows};
    Image<float> part(window);
    source.read(0, window, AnyView::of(part.view()));
    for (i64 sx = 0; sx < out.grid.width; ++sx) {
      const i64 x0 = sx * stride * f;
      double sum = 0;
      i64 n = 0;
      for (i64 y = y0; y < y0 + rows; ++y)
        for (i64 x = x0; x < std::min(grid.width, x0 + f); ++x)
          if (std::isfinite(part(x, y))) sum += part(x, y), ++n;
      out.h(sx, sy) = n ? static_cast<float>(sum / double(n)) : std::numeric_limits<float>::quiet_NaN();
    }
  }
  return out;
}

Level halve(const Level& in) {
  Level out;
  out.grid = in.grid;
  out.grid.width = (in.grid.width + 1) / 2;
  out.grid.height = (in.grid.height + 1) / 2;
  out.grid.dx *= 2, out.grid.dy *= 2;
  out.grid.e0 += 0.5 * in.grid.dx, out.grid.n0 += 0.5 * in.grid.dy;
  out.lattice = out.grid;
  out.h = Image<float>(out.grid.width, out.grid.height);
  for (i64 y = 0; y < out.grid.height; ++y)
    for (i64 x = 0; x < out.grid.width; ++x) {
      double sum = 0;
      int n = 0;
      for (i64 v = 2 * y; v < std::min(2 * y + 2, in.grid.height); ++v)
        for (i64 u = 2 * x; u < std::min(2 * x + 2, in.grid.width); ++u)
          if (std::isfinite(in.h(u, v))) sum += in.h(u, v), ++n;
      out.h(x, y) = n ? static_cast<float>(sum / n) : std::numeric_limits<float>::quiet_NaN();
    }
  return out;
}

double bilinear(const Level& l, double e, double n) {
  Eigen::Vector2d c = l.grid.cell_of(e, n);
  // A position on a cell centre (whole-cell shifts on one lattice) reads that
  // cell alone: rounding must not bring in a NaN neighbour at weight 1e-12.
  for (int k = 0; k < 2; ++k)
    if (std::abs(c[k] - std::round(c[k])) < 1e-6) c[k] = std::round(c[k]);
  const double fx = std::floor(c.x()), fy = std::floor(c.y());
  const i64 x = static_cast<i64>(fx), y = static_cast<i64>(fy);
  if (x < 0 || y < 0 || x + 1 >= l.grid.width || y + 1 >= l.grid.height) return std::numeric_limits<double>::quiet_NaN();
  const double a = c.x() - fx, b = c.y() - fy;
  return (1 - b) * ((1 - a) * l.h(x, y) + a * l.h(x + 1, y)) + b * ((1 - a) * l.h(x, y + 1) + a * l.h(x + 1, y + 1));
}

// Whether b's cells sit on a's lattice (same cell size, origins a whole
// number of cells apart), so that shifts by whole cells need no interpolation.
bool same_lattice(const DsmGrid& a, const DsmGrid& b) {
  auto whole = [](double v) { return std::abs(v - std::round(v)) < 1e-6; };
  return std::abs(a.dx - b.dx) < 1e-9 * std::abs(a.dx) && std::abs(a.dy - b.dy) < 1e-9 * std::abs(a.dy) &&
         whole((b.e0 - a.e0) / a.dx) && whole((b.n0 - a.n0) / a.dy);
}

// `l` resampled (bilinear) onto the lattice of `like`, over l's extent.
Level onto_lattice(const Level& l, const DsmGrid& like) {
  const Eigen::Vector2d first = like.cell_of(l.grid.e0, l.grid.n0);
  const Eigen::Vector2d last = like.cell_of(l.grid.easting(double(l.grid.width - 1)), l.grid.northing(double(l.grid.height - 1)));
  const i64 i0 = static_cast<i64>(std::ceil(first.x())), j0 = static_cast<i64>(std::ceil(first.y()));
  const i64 i1 = static_cast<i64>(std::floor(last.x())), j1 = static_cast<i64>(std::floor(last.y()));
  Level out;
  out.grid = like;
  out.grid.e0 = like.easting(double(i0)), out.grid.n0 = like.northing(double(j0));
  out.grid.width = std::max<i64>(0, i1 - i0 + 1), out.grid.height = std::max<i64>(0, j1 - j0 + 1);
  out.lattice = out.grid;
  out.h = Image<float>(out.grid.width, out.grid.height);
  for (i64 y = 0; y < out.grid.height; ++y)
    for (i64 x = 0; x < out.grid.width; ++x)
      out.h(x, y) = static_cast<float>(bilinear(l, out.grid.easting(double(x)), out.grid.northing(double(y))));
  return out;
}

// The vertex of the quadratic fitted by least squares to costs c[j + r][i + r]
// at whole-cell offsets (i, j) in [-r, r]^2, when it is a minimum within
// `limit` cells; nullopt otherwise.
std::optional<Eigen::Vector2d> quadratic_vertex(const std::vector<std::vector<double>>& c, int r, double limit) {
  Eigen::MatrixXd a((2 * r + 1) * (2 * r + 1), 6);
  Eigen::VectorXd b(a.rows());
  int k = 0;
  for (int j = -r; j <= r; ++j)
    for (int i = -r; i <= r; ++i, ++k) {
      const double v = c[static_cast<std::size_t>(j + r)][static_cast<std::size_t>(i + r)];
      if (!std::isfinite(v)) return std::nullopt;
      a.row(k) << 1, i, j, i * i, i * j, j * j;
      b(k) = v;
    }
  const Eigen::VectorXd q = a.colPivHouseholderQr().solve(b);
  Eigen::Matrix2d h;
  h << 2 * q(3), q(4), q(4), 2 * q(5);
  if (!(h(0, 0) > 0 && h.determinant() > 0)) return std::nullopt;
  const Eigen::Vector2d v = -h.inverse() * Eigen::Vector2d(q(1), q(2));
  if (!(v.cwiseAbs().maxCoeff() <= limit)) return std::nullopt;
  return v;
}

double median_of(std::vector<double>& v) {
  const auto k = static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), v.begin() + k, v.end());
  return v[static_cast<std::size_t>(k)];
}

// The height differences lidar(E + dx, N + dy) - fused(E, N) over the fused
// level's valid (sampled) cells.
struct Sampler {
  const Level* fused;
  const Level* lidar;
  std::vector<double> d;
  std::vector<std::uint8_t> keep;  // per fused cell (row-major); empty: every cell
  void differences(double dx, double dy) {
    d.clear();
    std::size_t k = 0;
    for (i64 y = 0; y < fused->grid.height; ++y)
      for (i64 x = 0; x < fused->grid.width; ++x, ++k) {
        const float f = fused->h(x, y);
        if (!std::isfinite(f) || (!keep.empty() && !keep[k])) continue;
        const double l = bilinear(*lidar, fused->grid.easting(double(x)) + dx, fused->grid.northing(double(y)) + dy);
        if (std::isfinite(l)) d.push_back(l - f);
      }
  }
};

struct Evaluation {
  double cost = std::numeric_limits<double>::infinity(), dz = 0;
};

Evaluation evaluate(Sampler& s, double dx, double dy, double clip, i64& evaluations) {
  ++evaluations;
  s.differences(dx, dy);
  Evaluation e;
  if (s.d.size() < 100) return e;
  e.dz = median_of(s.d);  // reorders s.d; the sum below does not care
  double sum = 0;
  for (const double v : s.d) sum += std::min(std::abs(v - e.dz), clip);
  e.cost = sum / double(s.d.size());
  return e;
}

DsmDifference difference_stats(std::vector<double> d) {
  DsmDifference r;
  r.cells = static_cast<i64>(d.size());
  if (d.empty()) return r;
  double sq = 0;
  i64 within = 0;
  std::vector<double> a;
  a.reserve(d.size());
  for (const double v : d) sq += v * v, within += std::abs(v) <= 1.0, a.push_back(std::abs(v));
  r.rmse_m = std::sqrt(sq / double(d.size()));
  r.within_1m = double(within) / double(d.size());
  r.median_abs_m = median_of(a);
  const double m = median_of(d);
  for (std::size_t k = 0; k < d.size(); ++k) a[k] = std::abs(d[k] - m);
  r.nmad_m = 1.4826 * median_of(a);
  return r;
}

// Picks the sampled fused cells whose LiDAR position at (dx, dy) is a roof
// cell of `mask` (on the LiDAR level's grid, nearest cell); returns how many.
i64 pick_roof_cells(Sampler& s, const Image<std::uint8_t>& mask, double dx, double dy) {
  s.keep.clear();
  i64 picked = 0;
  const DsmGrid& lg = s.lidar->grid;
  for (i64 y = 0; y < s.fused->grid.height; ++y)
    for (i64 x = 0; x < s.fused->grid.width; ++x) {
      const Eigen::Vector2d c = lg.cell_of(s.fused->grid.easting(double(x)) + dx, s.fused->grid.northing(double(y)) + dy);
      const i64 i = static_cast<i64>(std::lround(c.x())), j = static_cast<i64>(std::lround(c.y()));
      const bool roof = i >= 0 && j >= 0 && i < lg.width && j < lg.height && mask(i, j) != 0 &&
                        std::isfinite(s.fused->h(x, y));
      s.keep.push_back(roof ? 1 : 0);
      picked += roof;
    }
  return picked;
}

// The LiDAR's building mask is classified in square tiles whose scratch
// (building_mask.cpp: six float rasters over the tile grown by its halo)
// takes at most a quarter of the budget, or a tile of 64 cells.
struct MaskTiles {
  i64 side = 64;
  double bytes = 0;  // one tile's scratch
};
MaskTiles mask_tiles(double cell_m, const BuildingMaskOptions& o, i64 budget) {
  const i64 halo = building_mask_halo(cell_m, o);
  MaskTiles t;
  t.side = std::max<i64>(64, static_cast<i64>(std::sqrt(0.25 * double(budget) / 24.0)) - 2 * halo);
  const double grown_side = double(t.side + 2 * halo);
  t.bytes = 24.0 * grown_side * grown_side;
  return t;
}

// The building mask of `lidar`, classified tile by tile: the same mask as one
// pass over the whole level (building_mask.hpp) with one tile's scratch.
Image<std::uint8_t> lidar_building_mask(const Level& lidar, const BuildingMaskOptions& o, i64 tile_side) {
  Image<std::uint8_t> mask(lidar.h.rect());
  const double cell_m = std::abs(lidar.grid.dx);
  for (i64 y = 0; y < lidar.grid.height; y += tile_side)
    for (i64 x = 0; x < lidar.grid.width; x += tile_side) {
      const Rect tile = Rect{x, y, tile_side, tile_side}.intersect(mask.rect());
      classify_buildings(lidar.h.cview(), cell_m, o, mask.view().sub(tile));
    }
  return mask;
}

i64 stride_for(const DsmGrid& g, i64 max_samples) {
  const double cells = double(g.width) * double(g.height);
  return std::max<i64>(1, static_cast<i64>(std::ceil(std::sqrt(cells / double(max_samples)))));
}

}  // namespace

AlignSummary align_dsms(const RasterSource& lidar, const DsmGrid& lidar_grid, const RasterSource& fused,
                        const DsmGrid& fused_grid, const AlignOptions& options) {
  options.validate();
  const Stopwatch watch;
  if (!(lidar_grid.zone == fused_grid.zone))
    fail_input("align: the LiDAR is on UTM zone ", lidar_grid.zone.name(), " and the fused DSM on ", fused_grid.zone.name());
  AlignSummary s;
  // The smallest decimation that lets what the search holds fit the budget:
  // the LiDAR and its pyramid (a third more), its building mask (a byte per
  // cell), its copy on the fused lattice when it is on another one, the
  // fused cells sampled at every level, and one tile's mask classification.
  const double lidar_cells = double(lidar_grid.width) * double(lidar_grid.height);
  const double fused_cells = double(fused_grid.width) * double(fused_grid.height);
  const bool resampled = !same_lattice(fused_grid, lidar_grid);
  const double cell_bytes = 4.0 * lidar_cells * 4.0 / 3.0 + (options.cells != AlignCells::All ? lidar_cells : 0.0) +
                            (resampled ? 4.0 * std::min(lidar_cells, fused_cells) : 0.0);
  const i64 budget = options.stream.memory_budget;
  const MaskTiles tiles = mask_tiles(std::abs(lidar_grid.dx), options.buildings, budget);
  const double fixed_bytes = 4.0 * double(options.max_samples) * 4.0 / 3.0 + (options.cells != AlignCells::All ? tiles.bytes : 0.0);
  const double room = double(budget) - fixed_bytes;
  if (!(room > 0.25 * double(budget)))
    fail_input("align: a memory budget of ", budget >> 20, " MiB is too small for the building mask's tiles and ",
               options.max_samples, " samples (", static_cast<i64>(fixed_bytes) >> 20,
               " MiB; raise --memory, lower max_samples or buildings.max_building_m)");
  s.decimation = std::max(1, static_cast<int>(std::ceil(std::sqrt(cell_bytes / room))));
  // The levels: the DSMs decimated by s.decimation, then halved while a level's
  // cell is at most an eighth of the search radius and it has 128 cells a side.
  std::vector<i64> factors{s.decimation};
  for (DsmGrid g = decimated(fused_grid, s.decimation);
       g.dx * 2 <= options.max_shift_m / 4 && g.width >= 128 && g.height >= 128 && factors.size() < 8;
       g = decimated(fused_grid, factors.back()))
    factors.push_back(2 * factors.back());
  std::vector<Level> f_levels, l_levels;
  l_levels.push_back(load(lidar, lidar_grid, s.decimation, 1));
  for (const i64 factor : factors) {
    f_levels.push_back(load(fused, fused_grid, factor, stride_for(decimated(fused_grid, factor), options.max_samples)));
    if (l_levels.size() < f_levels.size()) l_levels.push_back(halve(l_levels.back()));
  }
  s.levels = static_cast<int>(f_levels.size());

  // Coarsest level: every shift on its cells within the radius.
  double bx = 0, by = 0;
  Evaluation best;
  {
    const Level& f = f_levels.back();
    Sampler sampler{&f, &l_levels.back(), {}, {}};
    const double cell = f.lattice.dx;
    const int r = static_cast<int>(std::ceil(options.max_shift_m / cell));
    for (int j = -r; j <= r; ++j)
      for (int i = -r; i <= r; ++i) {
        const Evaluation e = evaluate(sampler, i * cell, j * cell, options.clip_m, s.evaluations);
        if (e.cost < best.cost) best = e, bx = i * cell, by = j * cell;
      }
  }
  // Finer levels: +-2 of their cells around the best.
  for (std::size_t k = f_levels.size() - 1; k-- > 0;) {
    const Level& f = f_levels[k];
    Sampler sampler{&f, &l_levels[k], {}, {}};
    const double cell = f.lattice.dx, cx = bx, cy = by;
    best = {};
    for (int j = -2; j <= 2; ++j)
      for (int i = -2; i <= 2; ++i) {
        const Evaluation e = evaluate(sampler, cx + i * cell, cy + j * cell, options.clip_m, s.evaluations);
        if (e.cost < best.cost) best = e, bx = cx + i * cell, by = cy + j * cell;
      }
  }
  // The finest level, the LiDAR on the fused lattice: whole-cell shifts are
  // then lookups, all equally sharp (interpolating at sub-cell shifts blurs
  // the LiDAR by an amount that depends on the shift's fraction, and against
  // a stereo DSM's soft edges the blur alone makes half-cell shifts look
  // better: a ripple of the cost that decides among shifts the data cannot
  // tell apart).
  const Level& f = f_levels.front();
  if (!same_lattice(f.lattice, l_levels.front().grid)) l_levels.front() = onto_lattice(l_levels.front(), f.lattice);
  const Level& l = l_levels.front();
  const double cell = f.lattice.dx;
  Sampler sampler{&f, &l, {}, {}};
  // Whole-cell search of +-r cells around the best on `on`.
  auto whole_cells = [&](Sampler& on, int r) {
    const double cx = std::round(bx / cell) * cell, cy = std::round(by / cell) * cell;
    best = {};
    for (int j = -r; j <= r; ++j)
      for (int i = -r; i <= r; ++i) {
        const Evaluation e = evaluate(on, cx + i * cell, cy + j * cell, options.clip_m, s.evaluations);
        if (e.cost < best.cost) best = e, bx = cx + i * cell, by = cy + j * cell;
      }
  };
  whole_cells(sampler, 1);
  if (!std::isfinite(best.cost))
    fail_input("align: the LiDAR and the fused DSM share too few valid cells (they must overlap)");
  Sampler* deciding = &sampler;
  // Sub-cell: the vertex of the quadratic through the 3 x 3 whole-cell costs
  // on `on` around (x, y) (within 0.1 cell of the truth on sharp and on soft
  // edges, where a 5 x 5 fit drifts toward the centre on sharp ones); (x, y)
  // itself when the costs are not a bowl.
  auto sub_cell = [&](Sampler& on, double x, double y) {
    std::vector<std::vector<double>> c(3, std::vector<double>(3));
    for (int j = -1; j <= 1; ++j)
      for (int i = -1; i <= 1; ++i)
        c[j + 1][i + 1] = evaluate(on, x + i * cell, y + j * cell, options.clip_m, s.evaluations).cost;
    const std::optional<Eigen::Vector2d> v = quadratic_vertex(c, 1, 1.0);
    return Eigen::Vector2d(x + (v ? v->x() * cell : 0.0), y + (v ? v->y() * cell : 0.0));
  };

  // The refinement on the LiDAR's roofs.
  Sampler roofs{&f, &l, {}, {}};
  if (options.cells != AlignCells::All) {
    const Image<std::uint8_t> mask = lidar_building_mask(l, options.buildings, tiles.side);
    const double all_x = bx, all_y = by;
    i64 picked = pick_roof_cells(roofs, mask, bx, by);
    if (picked >= options.min_building_samples) {
      whole_cells(roofs, 2);
      picked = pick_roof_cells(roofs, mask, bx, by);
      whole_cells(roofs, 1);
      s.cells = "buildings";
      deciding = &roofs;
    } else if (options.cells == AlignCells::Buildings) {
      fail_input("align: the LiDAR has ", picked, " sampled roof cells where the DSMs overlap (at least ",
                 options.min_building_samples, " needed to align on buildings; use all cells instead)");
    }
    s.building_samples = picked;
    if (s.cells == "buildings") {
      // What all cells would have given (reported beside), from the same whole-cell start.
      const Eigen::Vector2d all = sub_cell(sampler, all_x, all_y);
      s.all_cells_dx = all.x(), s.all_cells_dy = all.y();
    }
  }
  const Eigen::Vector2d shift = sub_cell(*deciding, bx, by);
  bx = shift.x(), by = shift.y();
  if (s.cells == "all") s.all_cells_dx = bx, s.all_cells_dy = by;
  // dz and the reported cost over all cells, at the shift.
  best = evaluate(sampler, bx, by, options.clip_m, s.evaluations);
  s.dx = bx, s.dy = by, s.dz = best.dz, s.cost_m = best.cost;

  sampler.differences(0, 0);
  s.before = difference_stats(sampler.d);
  sampler.differences(s.dx, s.dy);
  for (double& v : sampler.d) v -= s.dz;
  s.after = difference_stats(sampler.d);
  if (s.after.cells < 1000)
    fail_input("align: the LiDAR and the fused DSM share ", s.after.cells, " valid cells (at least 1000 needed)");
  s.seconds = watch.seconds();
  return s;
}

AlignSummary write_aligned_lidar(const fs::path& lidar_path, const fs::path& fused_path, const fs::path& out,
                                 const AlignOptions& options) {
  options.validate();
  const DsmGrid fused_grid = geometry::read_dsm_grid(fused_path);
  const auto fused = raster::GdalSource::open(fused_path);
  std::unique_ptr<RasterSource> lidar;
  std::unique_ptr<ChipFile> rasterized;  // a point cloud's DSM on the fused grid, removed at the end
  DsmGrid lidar_grid;
  if (is_point_cloud(lidar_path)) {
    rasterized = dsm_files::scratch_chip(out, "lidar", fused_grid, PixelType::F32);
    LasRasterOptions lo = options.las;
    lo.stream = options.stream;
    rasterize_las(lidar_path, fused_grid, *rasterized, lo);
    lidar_grid = fused_grid;
  } else {
    lidar_grid = geometry::read_dsm_grid(lidar_path);
    lidar = raster::GdalSource::open(lidar_path);
  }
  const RasterSource& lidar_source = rasterized ? static_cast<const RasterSource&>(*rasterized) : *lidar;
  const AlignSummary s = align_dsms(lidar_source, lidar_grid, *fused, fused_grid, options);
  // aligned(E, N) = lidar(E + dx, N + dy) - dz: the LiDAR on a grid moved by
  // (-dx, -dy), its heights lowered by dz, resampled onto the fused grid.
  DsmGrid moved = lidar_grid;
  moved.e0 -= s.dx;
  moved.n0 -= s.dy;
  FuseOptions fo;
  fo.grid = fused_grid;
  fo.stream = options.stream;
  const FuseInput input{&lidar_source, moved, -s.dz};
  auto chip = dsm_files::scratch_chip(out, "aligned", fused_grid, PixelType::F32);
  fuse_dsms({input}, *chip, nullptr, nullptr, fo);
  dsm_files::export_on_grid(*chip, fused_grid, out, {{"alignment", s.to_json()["convention"].get<std::string>()}},
                            std::numeric_limits<double>::quiet_NaN(), options.stream.resolved_threads());
  dsm_files::write_summary(out, s.to_json());
  return s;
}

}  // namespace tessera::stereo
