// `tessera bench dsm --work-dir DIR`: the pairwise DSM of the rectified pair
// in DIR/rect with the disparity DIR/disparity.tif (benchmarks/bench_dsm.sh
// makes them), on the pair's default grid.
//
//   --impl tessera   pairwise_dsm(): the residual pass and the gather kernel,
//                    streamed from the GeoTIFFs under --budget, into a chip;
//   --impl memory    the floor: maps and disparity read whole into memory,
//                    every pixel triangulated once (the same
//                    dsm_steps::triangulate_pixel, rows in parallel on
//                    --threads), one counting sort of all
//                    points by cell and the same per-cell median, into an
//                    in-memory raster; no residual pass (threshold off in
//                    both, so the two DSMs must be the same bits: "same" in
//                    the extra fields says whether they are).
// Extra fields: points, triangulations, cells, seconds of the steps.
#include <oneapi/tbb/parallel_for.h>
#include <oneapi/tbb/task_arena.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <limits>

#include "bench.hpp"
#include "tessera/core/chip_file.hpp"
#include "tessera/core/error.hpp"
#include "tessera/core/reduce.hpp"
#include "tessera/core/timer.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "tessera/stereo/dsm_steps.hpp"
#include "tessera/stereo/pairwise_dsm.hpp"

namespace tessera::app {
namespace {

namespace fs = std::filesystem;
using namespace tessera::stereo;

struct Inputs {
  RectifiedPair pair;
  fs::path disparity, dir;
};

Inputs inputs_of(const BenchArgs& args) {
  if (args.work_dir.empty()) fail_input("bench dsm: give --work-dir DIR holding rect/ and disparity.tif");
  Inputs in;
  in.dir = args.work_dir;
  in.pair = read_rectified_pair(in.dir / "rect");
  in.disparity = in.dir / "disparity.tif";
  return in;
}

// The whole-frame DSM held in memory: the floor of the rasterization.
Image<float> memory_dsm(const Inputs& in, const geometry::DsmGrid& grid, const StreamOptions& so, i64& points,
                        i64& triangulations, double& rasterize_seconds) {
  const Image<float> disparity = raster::read_image<float>(in.disparity);
  const Image<float> rmx = raster::read_image<float>(in.pair.ref_map(), 0), rmy = raster::read_image<float>(in.pair.ref_map(), 1);
  const Image<float> smx = raster::read_image<float>(in.pair.sec_map(), 0), smy = raster::read_image<float>(in.pair.sec_map(), 1);
  const auto source = raster::open_raster(in.disparity);
  PairwiseDsmOptions options;
  const dsm_steps::PairGeometry geo = dsm_steps::pair_geometry(in.pair, grid, raster_range(*source, 0, so), options);
  struct Point {
    std::int64_t cell;
    float h;
  };
  // Rows in parallel (each row's points in its own vector, joined in row
  // order), then one counting sort.
  std::vector<std::vector<Point>> rows(static_cast<std::size_t>(disparity.height()));
  std::vector<i64> row_triangulations(rows.size(), 0);
  tbb::task_arena arena(so.resolved_threads());
  arena.execute([&] {
    tbb::parallel_for(i64{0}, disparity.height(), [&](i64 y) {
      dsm_steps::GroundPoint pt;
      std::vector<Point>& out = rows[static_cast<std::size_t>(y)];
      for (i64 x = 0; x < disparity.width(); ++x) {
        const float d = disparity(x, y);
        if (!std::isfinite(d)) continue;
        ++row_triangulations[static_cast<std::size_t>(y)];
        if (!dsm_steps::triangulate_pixel(geo, x, y, d, rmx.cview(), rmy.cview(), smx.cview(), smy.cview(), pt)) continue;
        const Eigen::Vector2d c = grid.cell_of(pt.easting, pt.northing);
        const i64 ci = static_cast<i64>(std::floor(c.x() + 0.5)), cj = static_cast<i64>(std::floor(c.y() + 0.5));
        if (!grid.extent().contains(ci, cj) || !(pt.h >= geo.height_lo && pt.h <= geo.height_hi)) continue;
        out.push_back({cj * grid.width + ci, static_cast<float>(pt.h)});
      }
    });
  });
  std::vector<Point> all;
  for (std::size_t y = 0; y < rows.size(); ++y) {
    all.insert(all.end(), rows[y].begin(), rows[y].end());
    std::vector<Point>().swap(rows[y]);
    triangulations += row_triangulations[y];
  }
  points = static_cast<i64>(all.size());
  const Stopwatch rasterize;
  const std::size_t cells = static_cast<std::size_t>(grid.width * grid.height);
  std::vector<std::int64_t> offsets(cells + 1, 0);
  for (const Point& p : all) ++offsets[static_cast<std::size_t>(p.cell) + 1];
  for (std::size_t k = 0; k < cells; ++k) offsets[k + 1] += offsets[k];
  std::vector<float> sorted(all.size());
  {
    std::vector<std::int64_t> next(offsets.begin(), offsets.end() - 1);
    for (const Point& p : all) sorted[static_cast<std::size_t>(next[static_cast<std::size_t>(p.cell)]++)] = p.h;
  }
  Image<float> out(grid.width, grid.height);
  for (std::size_t k = 0; k < cells; ++k)
    out.data()[k] = dsm_steps::cell_value(
        std::span<float>(sorted.data() + offsets[k], static_cast<std::size_t>(offsets[k + 1] - offsets[k])), CellStatistic::Median);
  rasterize_seconds = rasterize.seconds();
  return out;
}

BenchResult bench_dsm(const BenchArgs& args) {
  // As the commands do: GDAL's block cache out of the budget (its default is
  // 5 % of the machine's memory).
  raster::set_gdal_cache_bytes(std::min<std::int64_t>(args.budget_bytes / 8, 16LL << 20));
  const Inputs in = inputs_of(args);
  StreamOptions so;
  so.tile_width = so.tile_height = args.tile;
  so.threads = args.threads;
  so.memory_budget = args.budget_bytes;
  const geometry::DsmGrid grid = default_pair_grid(in.pair, 0);
  BenchResult r;
  r.megapixels = static_cast<double>(in.pair.width) * static_cast<double>(in.pair.height) / 1e6;
  r.extra["cells"] = grid.width * grid.height;
  r.extra["rectified"] = {in.pair.width, in.pair.height};
  const fs::path memory_copy = in.dir / "bench_dsm_memory.f32";
  if (args.impl == "memory") {
    const Stopwatch timer;
    i64 points = 0, triangulations = 0;
    double rasterize_seconds = 0;
    const Image<float> dsm = memory_dsm(in, grid, so, points, triangulations, rasterize_seconds);
    r.seconds = timer.seconds();
    r.extra["rasterize_s"] = rasterize_seconds;  // the points to per-cell medians (one thread)
    r.extra["points"] = points;
    r.extra["triangulations"] = triangulations;
    // Kept for the tessera run to compare against.
    std::FILE* f = std::fopen(memory_copy.c_str(), "wb");
    if (f) {
      std::fwrite(dsm.data(), sizeof(float), static_cast<std::size_t>(dsm.rect().area()), f);
      std::fclose(f);
    }
    return r;
  }
  ChipInfo info;
  info.width = grid.width;
  info.height = grid.height;
  info.type = PixelType::F32;
  auto chip = ChipFile::create(in.dir / "bench_dsm.chip", info);
  const auto disparity = raster::open_raster(in.disparity);
  PairwiseDsmOptions options;
  options.grid = grid;
  options.max_residual_px = -1;
  options.stream = so;
  const Stopwatch timer;
  const PairwiseDsmSummary s = pairwise_dsm(in.pair, *disparity, *chip, nullptr, options);
  r.seconds = timer.seconds();
  r.extra["points"] = s.points;
  r.extra["triangulations"] = s.triangulations;
  r.extra["residual_pass_s"] = s.residual_stream.seconds;
  r.extra["gather_s"] = s.dsm_stream.seconds;
  r.extra["gather"] = s.dsm_stream.brief();
  if (fs::exists(memory_copy)) {
    // Row by row, so that the check adds no whole rasters to the peak.
    Image<float> memory_row(grid.width, 1);
    std::FILE* f = std::fopen(memory_copy.c_str(), "rb");
    bool same = f != nullptr;
    for (i64 y = 0; y < grid.height && same; ++y) {
      Image<float> row(Rect{0, y, grid.width, 1});
      chip->read(0, row.rect(), AnyView::of(row.view()));
      same = std::fread(memory_row.data(), sizeof(float), static_cast<std::size_t>(grid.width), f) ==
                 static_cast<std::size_t>(grid.width) &&
             std::memcmp(memory_row.data(), row.data(), sizeof(float) * static_cast<std::size_t>(grid.width)) == 0;
    }
    if (f) std::fclose(f);
    r.extra["same"] = same;
  }
  return r;
}

}  // namespace

void register_dsm_bench_cases() {
  register_bench_case({"dsm", {"tessera", "memory"},
                       "pairwise DSM of --work-dir's rect/ and disparity.tif: streamed, or the whole-frame in-memory floor",
                       bench_dsm});
}

}  // namespace tessera::app
