#include "output_folder.hpp"

#include <sys/stat.h>

#include <algorithm>
#include <fstream>
#include <iterator>

#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "tessera/core/atomic_file.hpp"
#include "tessera/core/error.hpp"
#include "tessera/core/file_digest.hpp"
#include "tessera/core/timer.hpp"

namespace tessera::app {
namespace fs = std::filesystem;

namespace {

// argv of this process, from /proc/self/cmdline (NUL-separated): the plugin
// that runs the commands does not see main()'s arguments.
std::vector<std::string> process_command_line() {
  std::ifstream in("/proc/self/cmdline", std::ios::binary);
  const std::string all((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::vector<std::string> argv;
  std::string::size_type start = 0;
  while (start < all.size()) {
    const auto end = all.find('\0', start);
    argv.push_back(all.substr(start, end == std::string::npos ? std::string::npos : end - start));
    if (end == std::string::npos) break;
    start = end + 1;
  }
  return argv;
}

bool not_before(const std::timespec& t, const std::timespec& start) {
  return t.tv_sec > start.tv_sec || (t.tv_sec == start.tv_sec && t.tv_nsec >= start.tv_nsec);
}

nlohmann::json file_entry(const fs::path& path, const std::string& shown) {
  std::error_code ec;
  const auto bytes = fs::file_size(path, ec);
  if (ec) fail_input("cannot read '", path.string(), "' for the manifest: ", ec.message());
  return {{"path", shown}, {"bytes", bytes}, {"digest", file_digest(path)}};
}

}  // namespace

OutputFolder::OutputFolder(fs::path folder, std::vector<std::string> inputs)
    : folder_(std::move(folder)), inputs_(std::move(inputs)) {
  // The kernel stamps files from its coarse clock: a file written after
  // this point is never older than it.
  clock_gettime(CLOCK_REALTIME_COARSE, &started_);
  std::error_code ec;
  fs::remove(folder_ / kFolderManifest, ec);
  if (ec && ec != std::errc::no_such_file_or_directory)
    fail_input("cannot remove the old manifest '", (folder_ / kFolderManifest).string(), "': ", ec.message());
  remove_stale_temporaries(folder_);  // what a killed run of a command left
}

void OutputFolder::commit() {
  nlohmann::json inputs = nlohmann::json::array();
  for (const std::string& input : inputs_) {
    if (input.empty()) continue;
    if (fs::is_directory(input)) {
      inputs.push_back({{"path", input}, {"folder", true}});
    } else {
      // Size and time, not a digest: an input may be a whole scene that the
      // command read only a window of.
      struct stat st {};
      if (::stat(input.c_str(), &st) != 0) fail_input("cannot read '", input, "' for the manifest");
      inputs.push_back({{"path", input}, {"bytes", st.st_size}, {"modified_unix_s", st.st_mtim.tv_sec}});
    }
  }
  std::vector<std::pair<std::string, fs::path>> written;
  std::vector<std::string> older;
  std::error_code ec;
  for (auto it = fs::recursive_directory_iterator(folder_, ec); !ec && it != fs::recursive_directory_iterator();
       it.increment(ec)) {
    if (!it->is_regular_file()) continue;
    const std::string rel = fs::relative(it->path(), folder_).generic_string();
    if (rel == kFolderManifest) continue;
    struct stat st {};
    if (::stat(it->path().c_str(), &st) != 0) fail_input("cannot read '", it->path().string(), "' for the manifest");
    if (not_before(st.st_mtim, started_)) {
      written.emplace_back(rel, it->path());
    } else {
      older.push_back(rel);
    }
  }
  if (ec) fail_input("cannot list the output folder '", folder_.string(), "': ", ec.message());
  std::sort(written.begin(), written.end());
  std::sort(older.begin(), older.end());
  nlohmann::json files = nlohmann::json::array();
  for (const auto& [rel, path] : written) files.push_back(file_entry(path, rel));
  std::error_code cwd_ec;
  const nlohmann::json manifest = {{"tool", "tessera"},
                                   {"version", tool_version()},
                                   {"command", process_command_line()},
                                   {"cwd", fs::current_path(cwd_ec).string()},
                                   {"inputs", inputs},
                                   {"files", files},
                                   {"older_files", older},
                                   {"completed_utc", utc_timestamp()}};
  write_file_atomically(folder_ / kFolderManifest, manifest.dump(2) + "\n");
}

}  // namespace tessera::app
