// `tessera bench KERNEL --impl NAME ...`: runs one implementation of one
// kernel in its own process and prints one JSON line
//   {"kernel", "impl", "size", "tile", "threads", "budget_mb", "seconds",
//    "mpix_per_s", "peak_rss_mb", "gdal_loaded", ...extra fields of the case}
// where peak_rss_mb is the process's peak resident set (getrusage), so a
// script can run the implementations side by side, each in a fresh process,
// and gdal_loaded says whether GDAL was mapped into the process (it must not
// be for the cases of the executable: engine, remap).
//
// A benchmark case is registered with register_bench_case() from one of the
// bench_<topic>.cpp files: the executable's (engine, remap) in
// register_bench_command() (bench.cpp), the GDAL library's (sgm, rpc-*,
// synth) when `tessera bench` is asked for one of them (plugins.hpp).
#pragma once

#include <nlohmann/json.hpp>

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace tessera::app {

struct BenchArgs {
  std::string kernel;
  std::string impl;
  std::int64_t size = 5000;       // image side in pixels
  std::int64_t tile = 500;        // tile side in pixels
  int threads = 0;                // 0 = all cores
  std::int64_t budget_bytes = 256LL << 20;
  bool files = false;             // stream from and to files instead of memory
  int disparities = 128;          // matchers
  std::string simd = "auto";      // SGM SIMD path (auto, portable, avx2, avx512)
  std::string work_dir;           // scratch folder for file benchmarks
};

struct BenchResult {
  double seconds = 0;             // the timed part only
  double megapixels = 0;          // for mpix_per_s
  nlohmann::json extra = nlohmann::json::object();  // case-specific fields
};

struct BenchCase {
  std::string kernel;
  std::vector<std::string> impls;
  std::string description;
  std::function<BenchResult(const BenchArgs&)> run;
};

void register_bench_case(BenchCase c);

}  // namespace tessera::app
