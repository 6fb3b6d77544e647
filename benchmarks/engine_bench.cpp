// Google Benchmark micro-benchmarks of the engine: a 7x7 box filter run
// directly over an image and streamed through core::stream() (the engine's
// per-tile overhead), and chip-file window reads (pread and mapped) and writes.
#include <benchmark/benchmark.h>

#include <filesystem>
#include <unistd.h>

#include "tessera/core/chip_file.hpp"
#include "tessera/core/stream.hpp"

namespace tessera {
namespace {

void box7(View<const float> src, View<float> dst) {
  for (i64 y = dst.y0(); y < dst.rect().bottom(); ++y)
    for (i64 x = dst.x0(); x < dst.rect().right(); ++x) {
      float s = 0;
      for (i64 dy = -3; dy <= 3; ++dy) {
        const float* row = &src(x - 3, y + dy);
        for (int dx = 0; dx < 7; ++dx) s += row[dx];
      }
      dst(x, y) = s / 49.f;
    }
}

void BM_BoxDirect(benchmark::State& state) {
  const i64 n = state.range(0);
  Image<float> in(Rect{-3, -3, n + 6, n + 6}, 1.f), out(n, n);
  for (auto _ : state) {
    box7(in.cview(), out.view());
    benchmark::DoNotOptimize(out.data());
  }
  state.SetItemsProcessed(state.iterations() * n * n);
}
BENCHMARK(BM_BoxDirect)->Arg(1000)->Unit(benchmark::kMillisecond);

void BM_BoxStreamed(benchmark::State& state) {
  const i64 n = state.range(0);
  ImageRaster<float> src(n, n, 1, 1.f), dst(n, n, 1);
  const Kernel<> k{.spec = {.name = "box7", .halo = 3, .inputs = {{.name = "in"}}, .outputs = {{.name = "out"}}},
                   .run = [](const auto&, const TileInputs& in, const TileOutputs& out) {
                     box7(in.get<float>(0), out.get<float>(0));
                   }};
  StreamOptions opt;
  opt.tile_width = opt.tile_height = state.range(1);
  opt.threads = 1;
  for (auto _ : state) stream(k, {&src}, {&dst}, opt);
  state.SetItemsProcessed(state.iterations() * n * n);
}
BENCHMARK(BM_BoxStreamed)->Args({1000, 100})->Args({1000, 250})->Args({1000, 500})->Unit(benchmark::kMillisecond);

void BM_ChipWindow(benchmark::State& state) {
  const bool write = state.range(0) == 2;
  const bool mapped = state.range(0) == 1;
  const auto path = std::filesystem::temp_directory_path() / ("tessera-bm-" + std::to_string(::getpid()) + ".chip");
  ChipInfo info;
  info.width = info.height = 4000;
  auto chip = ChipFile::create(path, info);
  if (mapped) chip->set_read_method(ChipFile::ReadMethod::Mapped);
  Image<float> tile(Rect{0, 0, 500, 500}, 2.f);
  i64 i = 0;
  for (auto _ : state) {
    const Rect r{(i % 8) * 500, ((i / 8) % 8) * 500, 500, 500};
    Image<float> t(r);
    if (write) chip->write<float>(0, t.cview());
    else chip->read<float>(0, t.view());
    ++i;
  }
  state.SetBytesProcessed(state.iterations() * 500 * 500 * 4);
}
// 0: pread, 1: mapped read, 2: write.
BENCHMARK(BM_ChipWindow)->Arg(0)->Arg(1)->Arg(2)->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace tessera

BENCHMARK_MAIN();
