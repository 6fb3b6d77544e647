#include "bench.hpp"

#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <iostream>
#include <map>
#include <thread>

#include "commands.hpp"
#include "plugins.hpp"
#include "tessera/core/error.hpp"
#include "tessera/core/units.hpp"

namespace tessera::app {

namespace {
std::map<std::string, BenchCase>& registry() {
  static std::map<std::string, BenchCase> cases;
  return cases;
}
}  // namespace

// The executable's bench_<topic>.cpp files; each registers its cases. The
// GDAL library's cases (kGdalBenchKernels) are registered when first asked for.
void register_engine_bench_cases();
void register_raster_bench_cases();

void register_bench_case(BenchCase c) {
  TESSERA_ASSERT(!registry().count(c.kernel), "bench case registered twice: ", c.kernel);
  registry().emplace(c.kernel, std::move(c));
}

void register_bench_command(CLI::App& app) {
  register_engine_bench_cases();
  register_raster_bench_cases();

  auto* cmd = app.add_subcommand("bench", "Benchmark one implementation of one kernel; prints one JSON line");
  auto args = std::make_shared<BenchArgs>();
  auto budget = std::make_shared<std::string>("256M");
  std::string kernels;
  for (const auto& [name, c] : registry()) kernels += (kernels.empty() ? "" : ", ") + name;
  for (const char* name : kGdalBenchKernels) kernels += std::string(", ") + name;
  cmd->add_option("kernel", args->kernel, "Kernel to benchmark: " + kernels)->required();
  cmd->add_option("--impl", args->impl, "Implementation (default: the case's first)");
  cmd->add_option("--size", args->size, "Image side in pixels")->check(CLI::PositiveNumber)->capture_default_str();
  cmd->add_option("--tile", args->tile, "Tile side in pixels")->check(tile_side())->capture_default_str();
  cmd->add_option("--threads", args->threads, "Worker threads (0 = all cores)")
      ->check(thread_count())->capture_default_str();
  cmd->add_option("--budget", *budget, "Memory budget (e.g. 128M)")->capture_default_str();
  cmd->add_flag("--files", args->files, "Stream from and to files rather than memory");
  cmd->add_option("--disparities", args->disparities, "Disparity range (matchers)")
      ->check(CLI::PositiveNumber)->capture_default_str();
  cmd->add_option("--simd", args->simd, "SGM SIMD path (sgm): auto, portable, avx2, avx512")->capture_default_str();
  cmd->add_option("--work-dir", args->work_dir, "Folder for the benchmark's files (default: a temporary folder)");

  cmd->callback([args, budget]() {
    // Any kernel the executable lacks may be one of the GDAL library's.
    static bool gdal_cases = false;
    if (!registry().count(args->kernel) && !gdal_cases) {
      gdal_library().register_bench_cases(&register_bench_case);
      gdal_cases = true;
    }
    auto it = registry().find(args->kernel);
    if (it == registry().end()) {
      std::string names;
      for (const auto& [name, c] : registry()) names += (names.empty() ? "" : ", ") + name;
      fail_input("unknown bench kernel '", args->kernel, "': available are ", names);
    }
    const BenchCase& c = it->second;
    if (args->impl.empty()) args->impl = c.impls.front();
    if (std::find(c.impls.begin(), c.impls.end(), args->impl) == c.impls.end()) {
      std::string names;
      for (const auto& n : c.impls) names += (names.empty() ? "" : ", ") + n;
      fail_input("kernel '", c.kernel, "' has no implementation '", args->impl, "': available are ", names);
    }
    args->budget_bytes = parse_byte_size(*budget);
    StreamOptions resolved;
    resolved.threads = args->threads;
    const int threads = resolved.resolved_threads();
    args->threads = threads;
    namespace fs = std::filesystem;
    fs::path created;
    if (args->work_dir.empty()) {
      created = fs::temp_directory_path() / ("tessera-bench-" + std::to_string(::getpid()));
      fs::create_directories(created);
      args->work_dir = created.string();
    }
    BenchResult r;
    try {
      r = c.run(*args);
    } catch (...) {
      if (!created.empty()) fs::remove_all(created);
      throw;
    }
    if (!created.empty()) fs::remove_all(created);
    nlohmann::json line = {{"kernel", c.kernel},
                           {"impl", args->impl},
                           {"size", args->size},
                           {"tile", args->tile},
                           {"threads", threads},
                           {"budget_mb", static_cast<double>(args->budget_bytes) / double(MiB)},
                           {"seconds", r.seconds},
                           {"mpix_per_s", r.seconds > 0 ? r.megapixels / r.seconds : 0.0},
                           {"peak_rss_mb", peak_rss_mib()},
                           {"gdal_loaded", gdal_loaded()}};
    for (auto& [k, v] : r.extra.items()) line[k] = v;
    std::cout << line.dump() << std::endl;
  });
}

}  // namespace tessera::app
