// `tessera bench rpc-project` and `tessera bench rpc-localize`: RPC points
// per second, Tessera against GDAL's RPC transformer, on the real RPC of
// ../shared/data/pleiades-reunion-pair/img_01.tif (found through
// $TESSERA_SHARED_DATA_DIR, else next to the build tree or the working
// directory).
//
//   --size S      S * S / 25 points (one million at the default 5000): a grid
//                 over the image at heights 2200..2400 m.
//   --impl tessera  geometry::project_many / localize_many on --threads
//                   threads (localization to 1e-9 px);
//   --impl gdal     GDALRPCTransform on the same points (GDAL is single
//                   threaded), GDAL's default inverse threshold (0.1 px).
// "mpix_per_s" is millions of points per second; "max_error_px" is the
// largest image-space error of the results (reprojection for localize,
// difference from tessera's exact projection for gdal's project).
#include <cpl_string.h>
#include <gdal.h>
#include <gdal_alg.h>
#include <oneapi/tbb/task_arena.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <vector>

#include "bench.hpp"
#include "tessera/core/error.hpp"
#include "tessera/geometry/rpc.hpp"

namespace tessera::app {
namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

std::filesystem::path bench_image() {
  namespace fs = std::filesystem;
  const fs::path rel = "pleiades-reunion-pair/img_01.tif";
  std::vector<fs::path> candidates;
  if (const char* env = std::getenv("TESSERA_SHARED_DATA_DIR")) candidates.push_back(fs::path(env) / rel);
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    // <root>/<build>/bin/tessera -> <root>/../shared/data
    candidates.push_back(exe.parent_path().parent_path().parent_path().parent_path() / "shared/data" / rel);
  }
  candidates.push_back(fs::current_path() / "../shared/data" / rel);
  for (const auto& c : candidates)
    if (fs::exists(c)) return c;
  fail_input("rpc benchmarks: cannot find ", rel.string(),
             " (set TESSERA_SHARED_DATA_DIR to the shared data folder)");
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
  explicit GdalTransformer(const std::filesystem::path& image) {
    GDALAllRegister();
    GDALDatasetH ds = GDALOpen(image.c_str(), GA_ReadOnly);
    if (!ds) fail_input(image.string(), ": GDAL cannot open it");
    GDALRPCInfoV2 info;
    const bool ok = GDALExtractRPCInfoV2(GDALGetMetadata(ds, "RPC"), &info);
    GDALClose(ds);
    if (!ok) fail_input(image.string(), ": GDAL finds no RPC");
    handle = GDALCreateRPCTransformerV2(&info, FALSE, 0.0, nullptr);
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
    const auto t0 = Clock::now();
    arena.execute([&] { geometry::project_many(r, p.lon, p.lat, p.h, x, y); });
    out.seconds = since(t0);
  } else {
    GdalTransformer g(path);
    std::vector<double> z = p.h;
    std::vector<int> ok(p.x.size());
    x = p.lon, y = p.lat;
    const auto t0 = Clock::now();
    GDALRPCTransform(g.handle, TRUE, static_cast<int>(x.size()), x.data(), y.data(), z.data(), ok.data());
    out.seconds = since(t0);
    for (std::size_t i = 0; i < x.size(); ++i) x[i] -= 0.5, y[i] -= 0.5;  // GDAL's corner convention
  }
  double err = 0;
  for (std::size_t i = 0; i < x.size(); ++i) err = std::max(err, std::hypot(x[i] - p.x[i], y[i] - p.y[i]));
  out.megapixels = static_cast<double>(n) / 1e6;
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
  if (a.impl == "tessera") {
    tbb::task_arena arena(a.threads);
    geometry::LocalizeSummary s;
    const auto t0 = Clock::now();
    arena.execute([&] { s = geometry::localize_many(r, p.x, p.y, p.h, lon, lat); });
    out.seconds = since(t0);
    failed = s.failed;
  } else {
    GdalTransformer g(path);
    std::vector<double> z = p.h;
    std::vector<int> ok(p.x.size());
    for (std::size_t i = 0; i < p.x.size(); ++i) lon[i] = p.x[i] + 0.5, lat[i] = p.y[i] + 0.5;
    const auto t0 = Clock::now();
    GDALRPCTransform(g.handle, FALSE, static_cast<int>(lon.size()), lon.data(), lat.data(), z.data(), ok.data());
    out.seconds = since(t0);
    for (int v : ok) failed += v ? 0 : 1;
  }
  double err = 0;
  for (std::size_t i = 0; i < lon.size(); ++i) {
    const Eigen::Vector2d q = r.project(lon[i], lat[i], p.h[i]);
    err = std::max(err, std::hypot(q.x() - p.x[i], q.y() - p.y[i]));
  }
  out.megapixels = static_cast<double>(n) / 1e6;
  out.extra["points"] = n;
  out.extra["failed"] = failed;
  out.extra["max_error_px"] = err;
  return out;
}

}  // namespace

void register_geometry_bench_cases() {
  register_bench_case({"rpc-project", {"tessera", "gdal"},
                       "RPC projection (lon, lat, h) -> (x, y), size^2/25 points", bench_project});
  register_bench_case({"rpc-localize", {"tessera", "gdal"},
                       "RPC localization (x, y, h) -> (lon, lat), size^2/25 points", bench_localize});
}

}  // namespace tessera::app
