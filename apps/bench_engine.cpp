// `tessera bench engine`: the streaming engine's overhead on a cheap kernel.
//
//   --impl tessera   y = 1.5 x + 2 streamed from a chip file to a chip file
//                    through core::stream() under --budget (input made before
//                    the clock starts; the output's commit, an fdatasync, is
//                    timed apart as "commit_seconds");
//   --impl floor     the same tile reads, arithmetic and tile writes on the
//                    same chip files in a plain parallel loop over tiles (one
//                    reused buffer per thread, no engine): what any
//                    file-backed streamer pays for the page cache, so
//                    tessera / floor is the engine's own efficiency;
//   --impl inmemory  the same arithmetic as a plain parallel loop over the
//                    same number of pixels held in RAM (warm), the ceiling.
#include <oneapi/tbb/blocked_range.h>
#include <oneapi/tbb/enumerable_thread_specific.h>
#include <oneapi/tbb/parallel_for.h>
#include <oneapi/tbb/task_arena.h>

#include <filesystem>
#include <vector>

#include "bench.hpp"
#include "tessera/core/chip_file.hpp"
#include "tessera/core/stream.hpp"
#include "tessera/core/tile_grid.hpp"
#include "tessera/core/timer.hpp"

namespace tessera::app {
namespace {


constexpr float kScale = 1.5f, kOffset = 2.0f;

float input_value(i64 x, i64 y) { return static_cast<float>((x * 7 + y * 13) % 4096); }

void scale_offset_rows(View<const float> s, View<float> d) {
  for (i64 y = d.y0(); y < d.rect().bottom(); ++y) {
    const float* a = &s(d.x0(), y);
    float* b = d.row(y);
    for (i64 x = 0; x < d.width(); ++x) b[x] = a[x] * kScale + kOffset;
  }
}

// Both file impls: make the input chip (before the clock), then time `run`
// (from the input chip to a new output chip), then the commit, then check.
template <class Run>
BenchResult bench_files(const BenchArgs& a, Run&& run) {
  namespace fs = std::filesystem;
  const fs::path dir = a.work_dir;
  ChipInfo info;
  info.width = info.height = a.size;
  info.type = PixelType::F32;
  auto in = ChipFile::create(dir / "engine_in.chip", info);
  StreamOptions opt;
  opt.tile_width = opt.tile_height = a.tile;
  opt.threads = a.threads;
  opt.memory_budget = a.budget_bytes;

  const Kernel<> gen{.spec = {.name = "fill", .outputs = {{.name = "in"}}},
                     .run = [](const auto&, const TileInputs&, const TileOutputs& out) {
                       const View<float> v = out.get<float>(0);
                       for (i64 y = v.y0(); y < v.rect().bottom(); ++y)
                         for (i64 x = v.x0(); x < v.rect().right(); ++x) v(x, y) = input_value(x, y);
                     }};
  stream(gen, {}, {in.get()}, opt);
  in->commit();
  auto src = ChipFile::open(dir / "engine_in.chip");
  auto out = ChipFile::create(dir / "engine_out.chip", info);

  BenchResult r;
  const Stopwatch run_timer;
  run(*src, *out, opt, r);
  r.seconds = run_timer.seconds();
  const Stopwatch commit_timer;
  out->commit();
  r.megapixels = static_cast<double>(a.size) * static_cast<double>(a.size) / 1e6;
  r.extra["commit_seconds"] = commit_timer.seconds();
  // Spot check, so that a broken engine cannot post a good number.
  const Image<float> check = ChipFile::open(dir / "engine_out.chip")->read_image<float>(0, Rect{a.size - 3, a.size - 2, 3, 2});
  for (i64 y = check.rect().y; y < check.rect().bottom(); ++y)
    for (i64 x = check.rect().x; x < check.rect().right(); ++x)
      TESSERA_ASSERT(check(x, y) == input_value(x, y) * kScale + kOffset, "wrong output at ", x, ",", y);
  return r;
}

BenchResult bench_streamed(const BenchArgs& a) {
  return bench_files(a, [](ChipFile& src, ChipFile& out, const StreamOptions& opt, BenchResult& r) {
    const Kernel<> kernel{.spec = {.name = "scale_offset", .inputs = {{.name = "in"}}, .outputs = {{.name = "out"}}},
                          .run = [](const auto&, const TileInputs& in, const TileOutputs& out) {
                            scale_offset_rows(in.get<float>(0), out.get<float>(0));
                          }};
    const StreamSummary summary = stream(kernel, {&src}, {&out}, opt);
    r.extra["tokens"] = summary.tokens;
    r.extra["accounted_peak_mb"] = static_cast<double>(summary.accounted_peak) / (1 << 20);
  });
}

BenchResult bench_floor(const BenchArgs& a) {
  return bench_files(a, [](ChipFile& src, ChipFile& out, const StreamOptions& opt, BenchResult&) {
    const TileGrid grid(Rect{0, 0, src.info().width, src.info().height}, opt.tile_width, opt.tile_height, 0);
    tbb::task_arena arena(opt.threads > 0 ? opt.threads : tbb::task_arena::automatic);
    arena.execute([&] {
      const auto tile_pixels = static_cast<std::size_t>(grid.tile_width() * grid.tile_height());
      tbb::enumerable_thread_specific<std::vector<float>> buffers(2 * tile_pixels);
      tbb::parallel_for(tbb::blocked_range<i64>(0, grid.size(), 1), [&](const tbb::blocked_range<i64>& ids) {
        std::vector<float>& buffer = buffers.local();
        for (i64 id = ids.begin(); id < ids.end(); ++id) {
          const Rect r = grid.tile(id).core;
          const View<float> in(buffer.data(), r, r.width), res(buffer.data() + tile_pixels, r, r.width);
          src.read(0, in);
          scale_offset_rows(in, res);
          out.write(0, View<const float>(res));
        }
      });
    });
  });
}

BenchResult bench_inmemory(const BenchArgs& a) {
  const i64 n = a.size;
  std::vector<float> in(static_cast<std::size_t>(n * n)), out(static_cast<std::size_t>(n * n));
  tbb::task_arena arena(a.threads);
  arena.execute([&] {
    tbb::parallel_for(tbb::blocked_range<i64>(0, n), [&](const tbb::blocked_range<i64>& rows) {
      for (i64 y = rows.begin(); y < rows.end(); ++y)
        for (i64 x = 0; x < n; ++x) in[static_cast<std::size_t>(y * n + x)] = input_value(x, y);
    });
  });
  const Stopwatch timer;
  arena.execute([&] {
    tbb::parallel_for(tbb::blocked_range<i64>(0, n), [&](const tbb::blocked_range<i64>& rows) {
      for (i64 y = rows.begin(); y < rows.end(); ++y) {
        const float* s = in.data() + y * n;
        float* d = out.data() + y * n;
        for (i64 x = 0; x < n; ++x) d[x] = s[x] * kScale + kOffset;
      }
    });
  });
  BenchResult r;
  r.seconds = timer.seconds();
  r.megapixels = static_cast<double>(n) * static_cast<double>(n) / 1e6;
  TESSERA_ASSERT(out.back() == in.back() * kScale + kOffset, "wrong in-memory result");
  return r;
}

}  // namespace

void register_engine_bench_cases() {
  register_bench_case(BenchCase{"engine", {"tessera", "floor", "inmemory"},
                                "y = 1.5 x + 2: streamed chip-to-chip, the same tile I/O in a plain loop, "
                                "and a plain in-memory loop",
                                [](const BenchArgs& a) {
                                  if (a.impl == "tessera") return bench_streamed(a);
                                  if (a.impl == "floor") return bench_floor(a);
                                  return bench_inmemory(a);
                                }});
}

}  // namespace tessera::app
