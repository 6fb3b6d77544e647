// --memory / --threads, shared by every streaming command, the process
// figures of the commands' summaries, and the tool version manifests
// record. Built into both the executable and libtessera-gdal.so
// (plugins.hpp): stateless, so each side has its own copy.
#include "commands.hpp"

#include <dlfcn.h>

#include <algorithm>
#include <filesystem>
#include <thread>

#include "tessera/core/error.hpp"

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

int max_threads() { return std::max(16, 4 * static_cast<int>(std::thread::hardware_concurrency())); }

CLI::Validator thread_count() {
  return CLI::Validator(
      [](std::string& text) -> std::string {
        long v = -1;
        try {
          std::size_t used = 0;
          v = std::stol(text, &used);
          if (used != text.size()) v = -1;
        } catch (const std::exception&) {
        }
        if (v < 0 || v > max_threads())
          return "threads " + text + ": must be 0 (all cores) .. " + std::to_string(max_threads()) +
                 " (4 x this machine's hardware threads)";
        return "";
      },
      "0.." + std::to_string(max_threads()));
}

CLI::Validator tile_side() {
  return CLI::Validator(
      [](std::string& text) -> std::string {
        long long v = 0;
        try {
          std::size_t used = 0;
          v = std::stoll(text, &used);
          if (used != text.size()) v = 0;
        } catch (const std::exception&) {
        }
        if (v < kMinTileSide || v > kMaxTileSide)
          return "tile side " + text + ": must be " + std::to_string(kMinTileSide) + " .. " +
                 std::to_string(kMaxTileSide) + " pixels";
        return "";
      },
      std::to_string(kMinTileSide) + ".." + std::to_string(kMaxTileSide));
}

CLI::Validator non_empty_path() {
  return CLI::Validator(
      [](std::string& text) -> std::string { return text.empty() ? "the path must not be empty" : ""; }, "PATH");
}

void check_outputs(const std::vector<std::string>& inputs, const std::vector<std::string>& outputs) {
  namespace fs = std::filesystem;
  std::vector<std::pair<std::string, fs::path>> seen;  // outputs so far, by their resolved path
  for (const std::string& out : outputs) {
    if (out.empty()) continue;
    std::error_code ec;
    const fs::file_status link = fs::symlink_status(out, ec);
    if (fs::is_symlink(link))
      fail_input(out, ": is a symbolic link; give the file it points to (publishing would replace the link)");
    if (fs::exists(link) && !fs::is_regular_file(link))
      fail_input(out, ": exists and is not a regular file (a device, FIFO or folder); refusing to replace it");
    const fs::path resolved = fs::weakly_canonical(fs::absolute(out), ec);
    for (const auto& [other, other_resolved] : seen)
      if (resolved == other_resolved) fail_input(out, " and ", other, " are the same output file");
    seen.emplace_back(out, resolved);
    for (const std::string& in : inputs) {
      if (in.empty() || !fs::exists(in, ec)) continue;
      const bool same = fs::exists(out, ec) ? fs::equivalent(in, out, ec) : resolved == fs::weakly_canonical(fs::absolute(in), ec);
      if (same) fail_input(out, ": is the input ", in, "; refusing to overwrite an input");
    }
  }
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

CLI::Validator memory_size() {
  return CLI::Validator(
      [](std::string& text) -> std::string {
        std::int64_t bytes = 0;
        try {
          bytes = parse_byte_size(text);
        } catch (const std::exception&) {
          return "memory '" + text + "': a size such as 512M or 2G (K, M, G, T)";
        }
        if (bytes < kMinMemoryBudget)
          return "memory " + text + ": at least " + format_byte_size(kMinMemoryBudget) +
                 " (the smallest budget a command can run in)";
        return "";
      },
      "SIZE");
}

void add_engine_flags(CLI::App& cmd, EngineFlags& flags) {
  cmd.add_option("--memory", flags.memory, "Memory budget for tiles in flight (e.g. 256M, 2G)")
      ->check(memory_size())
      ->capture_default_str();
  cmd.add_option("--threads", flags.threads, "Worker threads (0 = all cores)")
      ->check(thread_count())
      ->capture_default_str();
}

}  // namespace tessera::app
