#include "stage_manifest.hpp"

#include <sys/stat.h>

#include <algorithm>
#include <cerrno>

#include "tessera/core/atomic_file.hpp"
#include "tessera/core/error.hpp"
#include "tessera/core/file_digest.hpp"

namespace tessera::stereo::pipeline_detail {

namespace fs = std::filesystem;
using nlohmann::json;


FileRecord DigestCache::record(const fs::path& file) {
  struct stat st {};
  if (::stat(file.c_str(), &st) != 0 || !S_ISREG(st.st_mode))
    fail_input(file.string(), ": missing (or not a regular file)");
  const std::int64_t mtime = std::int64_t(st.st_mtim.tv_sec) * 1000000000 + st.st_mtim.tv_nsec;
  const std::string key = fs::absolute(file).lexically_normal().string();
  auto [it, added] = digests_.try_emplace({key, std::int64_t(st.st_size), mtime});
  if (added) it->second = file_digest(file);
  FileRecord r;
  const fs::path rel = fs::path(key).lexically_relative(root_);
  r.path = (!rel.empty() && *rel.begin() != "..") ? rel.string() : key;
  r.size = st.st_size;
  r.digest = it->second;
  return r;
}

fs::path DigestCache::resolve(const std::string& recorded) const {
  const fs::path p(recorded);
  return p.is_absolute() ? p : root_ / p;
}

json StageManifest::to_json() const {
  const auto files = [](const std::vector<FileRecord>& v) {
    json a = json::array();
    for (const FileRecord& r : v) a.push_back({{"path", r.path}, {"size", r.size}, {"digest", r.digest}});
    return a;
  };
  return {{"stage", stage},   {"tool_version", tool_version}, {"options", options},
          {"inputs", files(inputs)}, {"outputs", files(outputs)},   {"summary", summary},
          {"seconds", seconds}, {"peak_rss_mib", peak_rss_mib}};
}

std::optional<StageManifest> StageManifest::from_json(const json& j) {
  try {
    StageManifest m;
    m.stage = j.at("stage").get<std::string>();
    m.tool_version = j.at("tool_version").get<std::string>();
    m.options = j.at("options");
    for (const char* key : {"inputs", "outputs"})
      for (const json& f : j.at(key))
        (key[0] == 'i' ? m.inputs : m.outputs)
            .push_back({f.at("path").get<std::string>(), f.at("size").get<std::int64_t>(), f.at("digest").get<std::string>()});
    m.summary = j.at("summary");
    m.seconds = j.at("seconds").get<double>();
    m.peak_rss_mib = j.at("peak_rss_mib").get<double>();
    return m;
  } catch (const json::exception&) {
    return std::nullopt;
  }
}


std::vector<fs::path> files_under(const fs::path& dir) {
  std::vector<fs::path> files;
  if (!fs::is_directory(dir)) return files;
  for (const fs::directory_entry& e : fs::recursive_directory_iterator(dir))
    if (e.is_regular_file() && temporary_file_pid(e.path().filename().string()) == 0) files.push_back(e.path());
  std::sort(files.begin(), files.end());
  return files;
}


}  // namespace tessera::stereo::pipeline_detail
