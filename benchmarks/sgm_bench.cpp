// Google Benchmark micro-benchmarks of sgm_match() (one thread, warm
// per-worker scratch): disparity evaluations per second by SIMD path, path
// count and cost, next to OpenCV StereoSGBM's modes on the same pair.
// Counter "DE/s": width * height * disparities per second.
#include <benchmark/benchmark.h>

#include <map>
#include <memory>
#include <random>

#include "tessera/stereo/matcher_opencv.hpp"
#include "tessera/stereo/sgm.hpp"

namespace {

using namespace tessera;
using namespace tessera::stereo;

struct Pair {
  Image<std::uint8_t> left, right;
};

// Random texture; the right view is the left shifted by 10 px.
const Pair& pair(i64 n) {
  static std::map<i64, Pair> cache;
  auto it = cache.find(n);
  if (it != cache.end()) return it->second;
  std::mt19937 rng(7);
  Pair p{Image<std::uint8_t>(n, n), Image<std::uint8_t>(n, n, 0)};
  for (i64 i = 0; i < n * n; ++i) p.left.data()[i] = static_cast<std::uint8_t>(rng() & 255);
  for (i64 y = 0; y < n; ++y)
    for (i64 x = 10; x < n; ++x) p.right(x, y) = p.left(x - 10, y);
  return cache.emplace(n, std::move(p)).first->second;
}

// Args: size, disparities, simd path (0 portable, 1 avx2, 2 avx512), paths, cost (0 census, 1 ad-grad).
void BM_Sgm(benchmark::State& state) {
  const i64 n = state.range(0);
  const int D = static_cast<int>(state.range(1));
  SgmOptions o;
  o.dmin = -D / 2;
  o.dmax = o.dmin + D - 1;
  o.simd = state.range(2) == 0 ? SimdPath::Portable : state.range(2) == 1 ? SimdPath::Avx2 : SimdPath::Avx512;
  o.paths = static_cast<int>(state.range(3));
  o.cost = state.range(4) == 0 ? SgmCost::Census : SgmCost::AdGradient;
  if (!simd_path_supported(o.simd)) {
    state.SkipWithError("SIMD path not supported on this CPU");
    return;
  }
  const Pair& p = pair(n);
  Image<float> disp(n, n);
  const std::int64_t bytes = sgm_scratch_bytes(n, n, n, n, o);
  std::unique_ptr<std::byte[]> scratch(new std::byte[static_cast<std::size_t>(bytes)]);
  const std::span<std::byte> span(scratch.get(), static_cast<std::size_t>(bytes));
  sgm_match<std::uint8_t>(p.left.view(), p.right.view(), disp.view(), o, {}, span);  // warm the scratch
  for (auto _ : state) {
    const SgmSummary s = sgm_match<std::uint8_t>(p.left.view(), p.right.view(), disp.view(), o, {}, span);
    benchmark::DoNotOptimize(s.valid);
  }
  state.counters["DE/s"] =
      benchmark::Counter(double(n) * double(n) * D * double(state.iterations()), benchmark::Counter::kIsRate);
  state.SetLabel(simd_path_name(o.simd) + " paths=" + std::to_string(o.paths) + " " + sgm_cost_name(o.cost));
}
BENCHMARK(BM_Sgm)
    ->ArgNames({"size", "D", "simd", "paths", "cost"})
    ->Args({500, 128, 2, 8, 0})
    ->Args({500, 128, 1, 8, 0})
    ->Args({500, 128, 0, 8, 0})
    ->Args({500, 128, 2, 4, 0})
    ->Args({500, 128, 2, 16, 0})
    ->Args({500, 128, 2, 8, 1})
    ->Args({1000, 128, 2, 8, 0})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// Args: size, disparities, mode (0 HH, 1 SGBM, 2 3WAY).
void BM_OpenCvSgbm(benchmark::State& state) {
  const i64 n = state.range(0);
  const int D = static_cast<int>(state.range(1));
  OpenCvSgbmOptions o;
  o.dmin = -D / 2;
  o.dmax = o.dmin + D - 1;
  o.mode = state.range(2) == 0 ? OpenCvSgbmMode::HH : state.range(2) == 1 ? OpenCvSgbmMode::SGBM
                                                                          : OpenCvSgbmMode::ThreeWay;
  const Pair& p = pair(n);
  Image<float> disp(n, n);
  for (auto _ : state) {
    const OpenCvSgbmSummary s = opencv_sgbm_match<std::uint8_t>(p.left.view(), p.right.view(), disp.view(), o);
    benchmark::DoNotOptimize(s.valid);
  }
  state.counters["DE/s"] =
      benchmark::Counter(double(n) * double(n) * D * double(state.iterations()), benchmark::Counter::kIsRate);
  state.SetLabel("opencv " + opencv_sgbm_mode_name(o.mode));
}
BENCHMARK(BM_OpenCvSgbm)
    ->ArgNames({"size", "D", "mode"})
    ->Args({500, 128, 0})
    ->Args({500, 128, 1})
    ->Args({500, 128, 2})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
