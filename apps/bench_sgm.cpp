// `tessera bench sgm`: dense matching of a synthetic textured pair.
//
//   --impl tessera      our SGM (8 paths, census 9x7) as a tile kernel
//                       streamed by core::stream() with --threads, --tile and
//                       --budget (chip files with --files, else memory), on
//                       the SIMD path of --simd (auto: the best this CPU
//                       has; a path the CPU lacks is an input error), so
//                       that one machine can time its AVX2 and AVX-512 paths
//                       side by side;
//   --impl tessera-mgm  the same with MGM's aggregation and defaults (8 paths);
//   --impl opencv-hh    OpenCV StereoSGBM MODE_HH (8 paths), whole image;
//   --impl opencv-sgbm  MODE_SGBM (5 paths, single pass), whole image;
//   --impl opencv-3way  MODE_SGBM_3WAY (3 paths), whole image.
// OpenCV runs with cv::setNumThreads(--threads). MODE_HH keeps the whole
// cost volume twice (about 11 GB at 5000 x 5000, D = 128): refused above
// 3000 x 3000.
//
// The pair: a random texture (box-filtered noise) and its right view built
// from a smooth disparity field (a tilted plane plus a raised square), so
// the paths see real disparity changes. Extra JSON fields: "disparities",
// "mde_per_s" (width * height * D / seconds / 1e6), "valid_fraction",
// "simd" (tessera: the path that ran), the stream's tile figures, and
// "cpu_seconds" with "cpu_ns_per_de": the user-mode CPU time of the
// process's threads over the timed part (getrusage; the kernel's page
// faults and zeroing are left out, as perf's cycles:u leaves them out),
// which other processes on a shared machine inflate far less than the
// wall-clock time, and that time per disparity evaluation (on one thread
// it times the matching itself).
#include <opencv2/core.hpp>
#include <sys/resource.h>

#include <cmath>
#include <filesystem>
#include <random>

#include "bench.hpp"
#include "tessera/core/chip_file.hpp"
#include "tessera/core/error.hpp"
#include "tessera/core/timer.hpp"
#include "tessera/stereo/matcher.hpp"

namespace tessera::app {
namespace {


// The true disparity of the synthetic pair at left pixel (x, y).
double synthetic_disparity(i64 x, i64 y, i64 size, int dmin, int dmax) {
  const double span = dmax - dmin;
  double d = dmin + 0.2 * span + 0.4 * span * (double(x) + double(y)) / (2.0 * double(size));
  const i64 a = size / 3, b = 2 * size / 3;
  if (x >= a && x < b && y >= a && y < b) d += 0.3 * span;
  return d;
}

// User-mode CPU seconds of the process so far (every thread).
double user_cpu_seconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return double(u.ru_utime.tv_sec) + double(u.ru_utime.tv_usec) * 1e-6;
}

struct Pair {
  Image<std::uint8_t> left, right;
};

Pair make_pair(i64 size, int dmin, int dmax) {
  // Texture: uniform noise box-filtered 3x3 (so sub-pixel sampling is smooth).
  std::mt19937 rng(12345);
  std::uniform_int_distribution<int> dist(0, 255);
  const i64 w = size + (dmax - dmin) + 8;
  Image<std::uint8_t> noise(w, size);
  for (i64 i = 0; i < w * size; ++i) noise.data()[i] = static_cast<std::uint8_t>(dist(rng));
  Image<float> texture(w, size);
  for (i64 y = 0; y < size; ++y)
    for (i64 x = 0; x < w; ++x) {
      int s = 0;
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx)
          s += noise(std::clamp<i64>(x + dx, 0, w - 1), std::clamp<i64>(y + dy, 0, size - 1));
      texture(x, y) = s / 9.0f;
    }
  Pair p{Image<std::uint8_t>(size, size), Image<std::uint8_t>(size, size, 0)};
  // Left pixel x shows texture at x; its match q = x + D(x) in the right view
  // shows the same texture point (forward warp with linear interpolation).
  for (i64 y = 0; y < size; ++y)
    for (i64 x = 0; x < size; ++x) p.left(x, y) = static_cast<std::uint8_t>(std::lround(texture(x, y)));
  for (i64 y = 0; y < size; ++y) {
    for (i64 q = 0; q < size; ++q) {
      // Solve x + D(x) = q by fixed-point iteration (D varies slowly).
      double x = q - synthetic_disparity(q, y, size, dmin, dmax);
      for (int it = 0; it < 3; ++it) x = q - synthetic_disparity(std::clamp<i64>(std::lround(x), 0, size - 1), y, size, dmin, dmax);
      const double xs = std::clamp(x, 0.0, double(w - 2));
      const i64 x0 = static_cast<i64>(std::floor(xs));
      const double t = xs - x0;
      p.right(q, y) = static_cast<std::uint8_t>(std::lround((1 - t) * texture(x0, y) + t * texture(x0 + 1, y)));
    }
  }
  return p;
}

stereo::MatcherOptions bench_options(int dmin, int dmax) {
  stereo::MatcherOptions o;
  o.dmin = dmin;
  o.dmax = dmax;
  o.sgm.intensity_min = o.opencv.intensity_min = 0;
  o.sgm.intensity_max = o.opencv.intensity_max = 255;
  o.opencv.block_size = 5;
  return o;
}

BenchResult run_sgm_bench(const BenchArgs& a) {
  const int D = a.disparities;
  const int dmin = -D / 2, dmax = dmin + D - 1;
  const i64 n = a.size;
  if (a.impl == "opencv-hh" && n > 3000)
    fail_input("bench sgm --impl opencv-hh: refused above --size 3000 (MODE_HH keeps the whole cost volume twice, "
               "about ", (4.0 * n * n * D) / double(1 << 30), " GiB here)");
  Pair pair = make_pair(n, dmin, dmax);
  stereo::MatcherOptions options = bench_options(dmin, dmax);
  options.sgm.simd = stereo::parse_simd_path(a.simd);
  if ((a.impl == "tessera" || a.impl == "tessera-mgm") && !stereo::simd_path_supported(options.sgm.simd))
    fail_input("bench sgm --simd ", a.simd, ": this CPU does not support that path");
  BenchResult r;
  r.megapixels = double(n) * double(n) / 1e6;
  i64 valid = 0;
  double cpu_seconds = 0;

  if (a.impl == "tessera" || a.impl == "tessera-mgm") {
    if (a.impl == "tessera-mgm") {
      options.algo = stereo::MatcherAlgo::Mgm;
      options.mgm.intensity_min = 0;
      options.mgm.intensity_max = 255;
      options.mgm.simd = options.sgm.simd;
    }
    std::vector<Image<std::uint8_t>> lb, rb;
    lb.push_back(std::move(pair.left));
    rb.push_back(std::move(pair.right));
    ImageRaster<std::uint8_t> left(std::move(lb)), right(std::move(rb));
    StreamOptions so;
    so.tile_width = so.tile_height = a.tile;
    so.threads = a.threads;
    so.memory_budget = a.budget_bytes;
    std::unique_ptr<ImageRaster<float>> mem_out;
    std::unique_ptr<ChipFile> chip_out;
    RasterSink* out = nullptr;
    if (a.files) {
      ChipInfo info;
      info.width = info.height = n;
      info.type = PixelType::F32;
      info.block_width = info.block_height = a.tile;
      chip_out = ChipFile::create(std::filesystem::path(a.work_dir) / "sgm_disparity.chip", info);
      out = chip_out.get();
    } else {
      mem_out = std::make_unique<ImageRaster<float>>(n, n, 1, 0.0f);
      out = mem_out.get();
    }
    const double cpu_start = user_cpu_seconds();
    const Stopwatch timer;
    const stereo::MatchSummary s = stereo::match_rasters(left, right, *out, nullptr, options, so);
    r.seconds = timer.seconds();
    cpu_seconds = user_cpu_seconds() - cpu_start;
    valid = s.valid;
    r.extra["simd"] = stereo::simd_path_name(options.sgm.simd == stereo::SimdPath::Auto ? stereo::best_simd_path()
                                                                                        : options.sgm.simd);
    r.extra["tiles"] = s.stream.tiles;
    r.extra["tokens"] = s.stream.tokens;
    r.extra["scratch_mb"] = double(s.stream.worker_bytes) / double(1 << 20);
    r.extra["accounted_peak_mb"] = double(s.stream.accounted_peak) / double(1 << 20);
  } else {
    options.opencv.mode = a.impl == "opencv-hh"     ? stereo::OpenCvSgbmMode::HH
                          : a.impl == "opencv-sgbm" ? stereo::OpenCvSgbmMode::SGBM
                                                    : stereo::OpenCvSgbmMode::ThreeWay;
    cv::setNumThreads(a.threads);
    Image<float> disp(n, n);
    const double cpu_start = user_cpu_seconds();
    const Stopwatch timer;
    const stereo::OpenCvSgbmSummary s = stereo::opencv_sgbm_match<std::uint8_t>(
        pair.left.view(), pair.right.view(), disp.view(), options.opencv_options());
    r.seconds = timer.seconds();
    cpu_seconds = user_cpu_seconds() - cpu_start;
    valid = s.valid;
  }
  r.extra["disparities"] = D;
  r.extra["mde_per_s"] = r.seconds > 0 ? double(n) * double(n) * D / r.seconds / 1e6 : 0.0;
  r.extra["cpu_seconds"] = cpu_seconds;
  r.extra["cpu_ns_per_de"] = cpu_seconds * 1e9 / (double(n) * double(n) * D);
  r.extra["valid_fraction"] = double(valid) / (double(n) * double(n));
  return r;
}

}  // namespace

void register_sgm_bench_cases() {
  register_bench_case(BenchCase{"sgm",
                                {"tessera", "tessera-mgm", "opencv-hh", "opencv-sgbm", "opencv-3way"},
                                "Dense stereo matching of a synthetic textured pair (MDE/s)",
                                run_sgm_bench});
}

}  // namespace tessera::app
