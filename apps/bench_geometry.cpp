// `tessera bench rpc-project` and `tessera bench rpc-localize`: RPC points
// per second, Tessera against GDAL's RPC transformer, on the real RPC of the
// repository's tests/data/pleiades-reunion-pair/img_01.tif (see bench_image()).
//
//   --size S      S * S / 25 points (one million at the default 5000): a grid
//                 over the image at heights 2200..2400 m.
//   --impl tessera  geometry::project_many / localize_many on --threads
//                   threads (localization to 1e-9 px);
//   --impl gdal     GDALRPCTransform on the same points (GDAL is single
//                   threaded), GDAL's default inverse threshold (0.1 px).
// rpc-localize compares at equal accuracy with two more impls:
//   --impl tessera-0.1px  localize_many at GDAL's default tolerance (0.1 px);
//   --impl gdal-1e-9px    GDAL with its dfPixErrThreshold at 1e-9 px and RPC_MAX_ITERATIONS=50
//                         (its fixed-matrix iteration converges linearly).
// "mpix_per_s" is millions of points per second; "max_error_px" is the
// largest image-space error of the results (reprojection for localize,
// difference from tessera's exact projection for gdal's project).
//
// `tessera bench raycast --impl exact|cached`: rays per second of
// geometry::raycast_many (RaycastMethod::Exact, the stepping that localizes
// the ray at every step, against RaycastMethod::Cached) with the same real
// RPC onto a synthetic 1000 x 1000 DSM of 0.5 m cells on UTM 40S under the
// image (ground at 2300 m with terrain and 400 box buildings of 3..30 m);
// --size S gives S * S / 250 rays (100 000 at the default 5000) on a grid of
// image points over the DSM. "mpix_per_s" is millions of rays per second;
// extra fields count hits, gaps, misses and the cached method's fallbacks.
// Every case also reports cpu_seconds and cpu_mpts_per_s (see cpu_now()).
#include <cpl_string.h>
#include <gdal.h>
#include <gdal_alg.h>
#include <oneapi/tbb/task_arena.h>
#include <unistd.h>

#include <ctime>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "bench.hpp"
#include "tessera/core/error.hpp"
#include "tessera/core/timer.hpp"
#include "tessera/geometry/raycast.hpp"
#include "tessera/geometry/rpc.hpp"

namespace tessera::app {
namespace {


// Process CPU seconds: on a shared, loaded machine the wall clock counts the
// time other processes hold the cores; "cpu_mpts_per_s" (points per CPU
// second, summed over threads) compares implementations more steadily.
double cpu_now() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

// Runs f, recording its wall seconds and process CPU seconds in out.
template <class F>
void time_into(BenchResult& out, F&& f) {
  const Stopwatch wall;
  const double c0 = cpu_now();
  f();
  out.seconds = wall.seconds();
  out.extra["cpu_seconds"] = cpu_now() - c0;
}

// The benchmarks' RPC image, pleiades-reunion-pair/img_01.tif of the
// repository's tests/data (tests/data/README.md), looked for in this order:
// under $TESSERA_TEST_DATA_DIR when set; next to the build tree of the running
// command (<root>/<build>/bin/tessera -> <root>/tests/data); under the working
// directory's tests/data (a run from the repository root). Throws InputError
// listing the places tried when none has it.
std::filesystem::path bench_image() {
  namespace fs = std::filesystem;
  const fs::path rel = "pleiades-reunion-pair/img_01.tif";
  std::vector<fs::path> candidates;
  if (const char* env = std::getenv("TESSERA_TEST_DATA_DIR")) candidates.push_back(fs::path(env) / rel);
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) candidates.push_back(exe.parent_path().parent_path().parent_path() / "tests/data" / rel);
  candidates.push_back(fs::current_path() / "tests/data" / rel);
  std::string tried;
  for (const auto& c : candidates) {
    if (fs::is_regular_file(c)) return c;
    tried += (tried.empty() ? "" : ", ") + c.string();
  }
  fail_input("rpc benchmarks: cannot find the test image ", rel.string(), " (tried ", tried,
             "; run from the repository root or set TESSERA_TEST_DATA_DIR to its tests/data)");
}

struct Points {
  std::vector<double> x, y, h, lon, lat;
};

// A grid of image points at heights 2200..2400 m and their ground points.
Points make_points(const geometry::RpcModel& r, std::int64_t n) {
  Points p;
  const auto side = static_cast<std::int64_t>(std::ceil(std::sqrt(static_cast<double>(n))));
  for (std::int64_t k = 0; k < n; ++k) {
    const double x = 1023.0 * static_cast<double>(k % side) / static_cast<double>(side - 1);
    const double y = 1023.0 * static_cast<double>(k / side) / static_cast<double>(side - 1);
    p.x.push_back(x), p.y.push_back(y), p.h.push_back(2200.0 + 200.0 * static_cast<double>(k % 7) / 6.0);
  }
  p.lon.resize(p.x.size()), p.lat.resize(p.x.size());
  geometry::localize_many(r, p.x, p.y, p.h, p.lon, p.lat);
  return p;
}

struct GdalTransformer {
  void* handle = nullptr;
  explicit GdalTransformer(const std::filesystem::path& image, double pixel_error_threshold = 0.0,
                           int max_iterations = 0) {
    GDALAllRegister();
    GDALDatasetH ds = GDALOpen(image.c_str(), GA_ReadOnly);
    if (!ds) fail_input(image.string(), ": GDAL cannot open it");
    GDALRPCInfoV2 info;
    const bool ok = GDALExtractRPCInfoV2(GDALGetMetadata(ds, "RPC"), &info);
    GDALClose(ds);
    if (!ok) fail_input(image.string(), ": GDAL finds no RPC");
    char** options = nullptr;
    if (max_iterations > 0) options = CSLSetNameValue(options, "RPC_MAX_ITERATIONS", std::to_string(max_iterations).c_str());
    handle = GDALCreateRPCTransformerV2(&info, FALSE, pixel_error_threshold, options);
    CSLDestroy(options);
    if (!handle) fail_input("GDALCreateRPCTransformerV2 failed");
  }
  ~GdalTransformer() { GDALDestroyRPCTransformer(handle); }
};

BenchResult bench_project(const BenchArgs& a) {
  const auto path = bench_image();
  const geometry::RpcModel r = geometry::read_rpc(path);
  const std::int64_t n = std::max<std::int64_t>(1, a.size * a.size / 25);
  Points p = make_points(r, n);
  std::vector<double> x(p.x.size()), y(p.x.size());
  BenchResult out;
  if (a.impl == "tessera") {
    tbb::task_arena arena(a.threads);
    time_into(out, [&] { arena.execute([&] { geometry::project_many(r, p.lon, p.lat, p.h, x, y); }); });
  } else {
    GdalTransformer g(path);
    std::vector<double> z = p.h;
    std::vector<int> ok(p.x.size());
    x = p.lon, y = p.lat;
    time_into(out, [&] {
      GDALRPCTransform(g.handle, TRUE, static_cast<int>(x.size()), x.data(), y.data(), z.data(), ok.data());
    });
    for (std::size_t i = 0; i < x.size(); ++i) x[i] -= 0.5, y[i] -= 0.5;  // GDAL's corner convention
  }
  double err = 0;
  for (std::size_t i = 0; i < x.size(); ++i) err = std::max(err, std::hypot(x[i] - p.x[i], y[i] - p.y[i]));
  out.megapixels = static_cast<double>(n) / 1e6;
  out.extra["cpu_mpts_per_s"] = out.megapixels / out.extra["cpu_seconds"].get<double>();
  out.extra["points"] = n;
  out.extra["max_error_px"] = err;
  return out;
}

BenchResult bench_localize(const BenchArgs& a) {
  const auto path = bench_image();
  const geometry::RpcModel r = geometry::read_rpc(path);
  const std::int64_t n = std::max<std::int64_t>(1, a.size * a.size / 25);
  Points p = make_points(r, n);
  std::vector<double> lon(p.x.size()), lat(p.x.size());
  BenchResult out;
  std::int64_t failed = 0;
  if (a.impl == "tessera" || a.impl == "tessera-0.1px") {
    tbb::task_arena arena(a.threads);
    geometry::LocalizeSummary s;
    geometry::LocalizeOptions o;
    if (a.impl == "tessera-0.1px") o.tolerance_px = 0.1;
    time_into(out, [&] { arena.execute([&] { s = geometry::localize_many(r, p.x, p.y, p.h, lon, lat, {}, o); }); });
    failed = s.failed;
    out.extra["careful"] = s.careful;
    out.extra["max_iterations_used"] = s.max_iterations_used;
    out.extra["tolerance_px"] = o.tolerance_px;
  } else {
    const bool tight = a.impl == "gdal-1e-9px";
    GdalTransformer g(path, tight ? 1e-9 : 0.0, tight ? 50 : 0);
    out.extra["tolerance_px"] = tight ? 1e-9 : 0.1;
    std::vector<double> z = p.h;
    std::vector<int> ok(p.x.size());
    for (std::size_t i = 0; i < p.x.size(); ++i) lon[i] = p.x[i] + 0.5, lat[i] = p.y[i] + 0.5;
    time_into(out, [&] {
      GDALRPCTransform(g.handle, FALSE, static_cast<int>(lon.size()), lon.data(), lat.data(), z.data(), ok.data());
    });
    for (int v : ok) failed += v ? 0 : 1;
  }
  double err = 0;
  for (std::size_t i = 0; i < lon.size(); ++i) {
    const Eigen::Vector2d q = r.project(lon[i], lat[i], p.h[i]);
    err = std::max(err, std::hypot(q.x() - p.x[i], q.y() - p.y[i]));
  }
  out.megapixels = static_cast<double>(n) / 1e6;
  out.extra["cpu_mpts_per_s"] = out.megapixels / out.extra["cpu_seconds"].get<double>();
  out.extra["points"] = n;
  out.extra["failed"] = failed;
  out.extra["max_error_px"] = err;
  return out;
}

// The synthetic DSM of the raycast benchmark, centred under image pixel (512, 512).
geometry::Dsm bench_dsm(const geometry::RpcModel& r) {
  const geometry::Localization c = geometry::localize(r, 512, 512, 2300);
  if (!c.ok()) fail_input("raycast benchmark: the RPC cannot localize the image centre");
  const geometry::UtmZone zone = geometry::utm_zone_for(c.lon, c.lat);
  const geometry::UtmProjection utm(zone);
  const Eigen::Vector2d en = utm.to_grid(c.lon, c.lat);
  const double e = en.x(), n = en.y();
  geometry::Dsm d;
  d.zone = zone, d.dx = 0.5, d.dy = -0.5;
  const i64 side = 1000;
  d.e0 = std::round(e) - 0.5 * side * d.dx, d.n0 = std::round(n) + 0.5 * side * d.dx;
  d.heights = Image<float>(side, side);
  for (i64 j = 0; j < side; ++j)
    for (i64 i = 0; i < side; ++i)
      d.heights(i, j) = static_cast<float>(2300 + 0.02 * i - 0.01 * j + 1.5 * std::sin(0.013 * i) * std::cos(0.017 * j));
  std::mt19937 rng(7);
  std::uniform_int_distribution<int> pos(0, static_cast<int>(side) - 1), size(10, 60);
  std::uniform_real_distribution<double> height(3, 30);
  for (int b = 0; b < 400; ++b) {
    const int i0 = pos(rng), j0 = pos(rng), w = size(rng), h = size(rng);
    const float top = static_cast<float>(2300 + height(rng));
    for (int j = j0; j < std::min<int>(static_cast<int>(side), j0 + h); ++j)
      for (int i = i0; i < std::min<int>(static_cast<int>(side), i0 + w); ++i) d.heights(i, j) = std::max(d.heights(i, j), top);
  }
  return d;
}

BenchResult bench_raycast(const BenchArgs& a) {
  const geometry::RpcModel r = geometry::read_rpc(bench_image());
  const geometry::Dsm dsm = bench_dsm(r);
  // Image points over the DSM: the projections of its inner 90 % at 2300 m.
  const geometry::UtmProjection utm(dsm.zone);
  const double w = 0.5 * 1000 * 0.9;
  const Eigen::Vector2d g0 = utm.to_geodetic(dsm.e0 + 0.05 * 1000 * dsm.dx, dsm.n0 - 0.05 * 1000 * dsm.dx);
  const Eigen::Vector2d g1 = utm.to_geodetic(dsm.e0 + 0.05 * 1000 * dsm.dx + w, dsm.n0 - 0.05 * 1000 * dsm.dx - w);
  const Eigen::Vector2d p0 = r.project(g0.x(), g0.y(), 2300), p1 = r.project(g1.x(), g1.y(), 2300);
  const std::int64_t n = std::max<std::int64_t>(1, a.size * a.size / 250);
  const auto side = static_cast<std::int64_t>(std::ceil(std::sqrt(static_cast<double>(n))));
  std::vector<double> x, y;
  for (std::int64_t k = 0; k < n; ++k) {
    const double u = static_cast<double>(k % side) / static_cast<double>(std::max<std::int64_t>(1, side - 1));
    const double v = static_cast<double>(k / side) / static_cast<double>(std::max<std::int64_t>(1, side - 1));
    x.push_back(p0.x() + u * (p1.x() - p0.x())), y.push_back(p0.y() + v * (p1.y() - p0.y()));
  }
  geometry::RaycastOptions o;
  o.method = a.impl == "exact" ? geometry::RaycastMethod::Exact : geometry::RaycastMethod::Cached;
  std::vector<geometry::RayHit> hits(x.size());
  geometry::RaycastSummary s;
  tbb::task_arena arena(a.threads);
  BenchResult out;
  time_into(out, [&] { arena.execute([&] { s = geometry::raycast_many(r, dsm, x, y, hits, o); }); });
  out.megapixels = static_cast<double>(n) / 1e6;
  out.extra["cpu_mpts_per_s"] = out.megapixels / out.extra["cpu_seconds"].get<double>();
  out.extra["rays"] = n;
  out.extra["hits"] = s.hits;
  out.extra["gaps"] = s.gaps;
  out.extra["misses"] = s.misses;
  out.extra["localization_failed"] = s.localization_failed;
  out.extra["exact_fallbacks"] = s.exact_fallbacks;
  double mean_h = 0;
  for (const auto& h : hits) mean_h += h.ok() ? h.h : 0;
  out.extra["mean_hit_h"] = s.hits ? mean_h / static_cast<double>(s.hits) : 0.0;
  return out;
}

}  // namespace

void register_geometry_bench_cases() {
  register_bench_case({"raycast", {"cached", "exact"},
                       "ray casting onto a synthetic DSM with buildings, size^2/250 rays", bench_raycast});
  register_bench_case({"rpc-project", {"tessera", "gdal"},
                       "RPC projection (lon, lat, h) -> (x, y), size^2/25 points", bench_project});
  register_bench_case({"rpc-localize", {"tessera", "gdal", "tessera-0.1px", "gdal-1e-9px"},
                       "RPC localization (x, y, h) -> (lon, lat), size^2/25 points", bench_localize});
}

}  // namespace tessera::app
