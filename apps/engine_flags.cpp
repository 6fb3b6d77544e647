// --memory / --threads, shared by every streaming command, the process
// figures of the commands' summaries, and the tool version manifests
// record. Built into both the executable and libtessera-gdal.so
// (plugins.hpp): stateless, so each side has its own copy.
#include "commands.hpp"

#include <dlfcn.h>

#include <algorithm>

#include "tessera/core/file_digest.hpp"
#include "tessera/core/units.hpp"

namespace tessera::app {

std::int64_t EngineFlags::memory_bytes() const { return parse_byte_size(memory); }

std::int64_t EngineFlags::gdal_cache_bytes() const { return std::min<std::int64_t>(memory_bytes() / 8, 16 * MiB); }

StreamOptions EngineFlags::stream(bool uses_gdal) const {
  StreamOptions so;
  so.threads = threads;
  so.memory_budget = memory_bytes() - (uses_gdal ? gdal_cache_bytes() : 0);
  return so;
}

std::string tool_version() {
  Dl_info info{};
  std::string version = TESSERA_VERSION;
  if (dladdr(reinterpret_cast<void*>(&tool_version), &info) != 0 && info.dli_fname != nullptr)
    version += "+" + file_digest(info.dli_fname);
  return version;
}

void add_process_figures(nlohmann::json& summary, const EngineFlags& flags, const Stopwatch& watch) {
  summary["peak_rss_mb"] = peak_rss_mib();
  summary["memory_budget_mb"] = static_cast<double>(flags.memory_bytes()) / static_cast<double>(MiB);
  summary["command_seconds"] = watch.seconds();
}

void add_engine_flags(CLI::App& cmd, EngineFlags& flags) {
  cmd.add_option("--memory", flags.memory, "Memory budget for tiles in flight (e.g. 256M, 2G)")
      ->capture_default_str();
  cmd.add_option("--threads", flags.threads, "Worker threads (0 = all cores)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
}

}  // namespace tessera::app
