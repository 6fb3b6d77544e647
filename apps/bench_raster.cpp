// tessera bench remap --impl tessera|opencv [--size N --tile T --threads T --budget B] [--files]
//
// A size x size float32 texture resampled bilinearly through a rotation (20
// degrees) + shear (0.15) map about the image centre (corners fall outside:
// NaN). Implementations:
//   * opencv:  cv::remap (INTER_LINEAR, float maps, constant NaN border) on
//              the same data in memory (bench_remap_opencv.cpp, in
//              libtessera-opencv.so);
//   * tessera: the remap kernel over the output's tiles in parallel, in
//              memory (engine_seconds: the same job through the streaming
//              engine over in-memory rasters), or with
//              --files the whole job from chip files to a chip file (the
//              inputs are generated, streamed, into --work-dir once and reused
//              when already there, so a script can time other tools on them).
// "seconds" is the best of 3 warm runs in memory (first_call_seconds is the
// first, which also touches fresh output memory), and one run with --files.
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>

#include "bench.hpp"
#include "bench_remap_scene.hpp"
#include "plugins.hpp"
#include "tessera/core/chip_file.hpp"
#include "tessera/core/error.hpp"
#include "tessera/core/kernel.hpp"
#include "tessera/core/raster_source.hpp"
#include "tessera/core/stream.hpp"
#include "tessera/core/tile_grid.hpp"
#include "tessera/core/timer.hpp"
#include "tessera/raster/remap.hpp"

namespace tessera::app {

namespace fs = std::filesystem;

namespace {

using bench_remap::RotationShear;
using bench_remap::texture_value;


// Writes the texture (1 band) or the map (2 bands) into a new chip, streamed.
void generate_chip(const fs::path& path, i64 size, bool map, const BenchArgs& args) {
  ChipInfo ci;
  ci.width = ci.height = size;
  ci.bands = map ? 2 : 1;
  ci.type = PixelType::F32;
  auto chip = ChipFile::create(path, ci);
  const RotationShear f(size);
  const Kernel<> kernel{.spec = {.name = map ? "generate-map" : "generate-texture",
                                 .outputs = {{.name = "out", .bands = ci.bands}}},
                        .run = [map, f](const auto&, const TileInputs&, const TileOutputs& out) {
                          const View<float> a = out.get<float>(0, 0);
                          for (i64 y = a.y0(); y < a.rect().bottom(); ++y)
                            for (i64 x = a.x0(); x < a.rect().right(); ++x) {
                              if (map) f(x, y, a(x, y), out.get<float>(0, 1)(x, y));
                              else a(x, y) = texture_value(x, y);
                            }
                        }};
  StreamOptions so;
  so.tile_width = so.tile_height = args.tile;
  so.threads = args.threads;
  so.memory_budget = args.budget_bytes;
  stream(kernel, {}, {chip.get()}, so);
  chip->commit();
}

bool chip_matches(const fs::path& path, i64 size, int bands) {
  if (!fs::exists(path)) return false;
  try {
    auto chip = ChipFile::open(path);
    return chip->chip_info().width == size && chip->chip_info().height == size && chip->chip_info().bands == bands &&
           chip->chip_info().type == PixelType::F32;
  } catch (const Error&) {
    return false;
  }
}

BenchResult run_remap(const BenchArgs& args) {
  const i64 n = args.size;
  BenchResult r;
  r.megapixels = double(n) * double(n) / 1e6;
  r.extra["map"] = "rotation 20 deg + shear 0.15, bilinear";

  if (args.files) {
    if (args.impl != "tessera") fail_input("bench remap --files: only --impl tessera streams from files");
    const fs::path dir = args.work_dir;
    const fs::path src_path = dir / "remap_src.chip", map_path = dir / "remap_map.chip",
                   out_path = dir / "remap_out.chip";
    if (!chip_matches(src_path, n, 1)) generate_chip(src_path, n, false, args);
    if (!chip_matches(map_path, n, 2)) generate_chip(map_path, n, true, args);
    std::error_code ec;
    fs::remove(out_path, ec);
    const Stopwatch timer;
    auto src = ChipFile::open(src_path);
    auto map = ChipFile::open(map_path);
    ChipInfo ci = map->chip_info();
    ci.bands = 1;
    ci.metadata.clear();
    auto out = ChipFile::create(out_path, ci);
    raster::RemapOptions opt;
    opt.stream.tile_width = opt.stream.tile_height = args.tile;
    opt.stream.threads = args.threads;
    opt.stream.memory_budget = args.budget_bytes;
    const raster::RemapSummary s = raster::remap(*src, *map, *out, opt);
    out->commit();
    r.seconds = timer.seconds();
    r.extra["tokens"] = s.stream.tokens;
    r.extra["tile_bytes_mb"] = double(s.stream.tile_bytes) / double(1 << 20);
    r.extra["accounted_peak_mb"] = double(s.stream.accounted_peak) / double(1 << 20);
    r.extra["largest_window_px"] = s.largest_window;
    r.extra["window_prepass_seconds"] = s.stream.plan_seconds;
    r.extra["stream_seconds"] = s.stream.seconds;
    r.extra["output"] = out_path.string();
    return r;
  }

  // In memory: the same texture and map for both implementations.
  const RotationShear f(n);
  // cv::remap lives in libtessera-opencv.so, so that this executable loads
  // no OpenCV (plugins.hpp).
  if (args.impl == "opencv") return opencv_library().bench_remap(args);

  std::vector<Image<float>> src_bands, map_bands;
  src_bands.emplace_back(n, n);
  map_bands.emplace_back(n, n);
  map_bands.emplace_back(n, n);
  for (i64 y = 0; y < n; ++y)
    for (i64 x = 0; x < n; ++x) {
      src_bands[0](x, y) = texture_value(x, y);
      f(x, y, map_bands[0](x, y), map_bands[1](x, y));
    }
  // The kernel in memory: tiles of the output in parallel, each over the
  // whole in-memory source (as cv::remap sees it); no copies.
  const Image<float>& src = src_bands[0];
  Image<float> out(n, n);
  const TileGrid grid(n, n, args.tile, 0);
  tbb::task_arena arena(args.threads);
  auto run_once = [&] {
    arena.execute([&] {
      tbb::parallel_for(i64{0}, grid.size(), [&](i64 id) {
        const Rect core = grid.tile(id).core;
        raster::remap_tile(src.cview(), std::nullopt, map_bands[0].cview().sub(core), map_bands[1].cview().sub(core),
                           out.view().sub(core), raster::Interpolation::Bilinear);
      });
    });
  };
  Stopwatch timer;
  run_once();
  r.extra["first_call_seconds"] = timer.seconds();
  double best = 1e30;
  for (int k = 0; k < 3; ++k) {
    timer.restart();
    run_once();
    best = std::min(best, timer.seconds());
  }
  r.seconds = best;
  // The same job through the streaming engine over in-memory rasters
  // (copies tiles in and out, derives the source windows from the map).
  const ImageRaster<float> src_raster([&] {
    std::vector<Image<float>> b;
    b.push_back(src.clone());
    return b;
  }());
  const ImageRaster<float> map_raster(std::move(map_bands));
  ImageRaster<float> out_raster(n, n, 1, 0.0f);
  raster::RemapOptions opt;
  opt.stream.tile_width = opt.stream.tile_height = args.tile;
  opt.stream.threads = args.threads;
  opt.stream.memory_budget = args.budget_bytes;
  raster::remap(src_raster, map_raster, out_raster, opt);  // warm-up
  timer.restart();
  const raster::RemapSummary s = raster::remap(src_raster, map_raster, out_raster, opt);
  r.extra["engine_seconds"] = timer.seconds();
  r.extra["engine_window_prepass_seconds"] = s.stream.plan_seconds;
  r.extra["tokens"] = s.stream.tokens;
  // Both paths compute the same pixels.
  r.extra["engine_equals_kernel"] =
      std::memcmp(out.data(), out_raster.band(0).data(), sizeof(float) * static_cast<std::size_t>(n * n)) == 0;
  return r;
}

}  // namespace

void register_raster_bench_cases() {
  register_bench_case(BenchCase{"remap", {"tessera", "opencv"},
                                "bilinear remap of a float32 image through a rotation+shear map", run_remap});
}

}  // namespace tessera::app
