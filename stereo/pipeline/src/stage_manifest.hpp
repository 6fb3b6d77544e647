// Stage manifests of `tessera run`: what makes a run resumable.
//
// A stage (one step for one pair, or a global step) records, after all its
// outputs are published, a manifest: the tool version, its options, each
// input file with its size and content digest, each output file likewise,
// and the stage's figures (summary) with its wall time and the process's
// peak RSS so far. A stage is up to date when its manifest parses, was
// written by this version with the same options, its inputs still have
// the recorded digests, and its outputs still exist with theirs. A stage
// about to run removes its manifest first, so a stage cut short (killed,
// failed) has none and runs again.
//
// Paths in a manifest are relative to the run's output folder when they lie
// inside it, absolute otherwise. Digests are cached per process by (path,
// size, modification time): a file is read once per run however many stages
// name it.
//
// Failure modes: unreadable inputs or outputs throw InputError naming the
// file (from file_digest); a corrupt manifest counts as missing.
#pragma once

#include <nlohmann/json.hpp>

#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <tuple>
#include <vector>

namespace tessera::stereo::pipeline_detail {

struct FileRecord {
  std::string path;  // relative to the run folder when inside it
  std::int64_t size = 0;
  std::string digest;
  bool operator==(const FileRecord&) const = default;
};

class DigestCache {
 public:
  explicit DigestCache(std::filesystem::path root) : root_(std::move(root)) {}
  const std::filesystem::path& root() const { return root_; }
  FileRecord record(const std::filesystem::path& file);
  std::filesystem::path resolve(const std::string& recorded) const;  // a FileRecord's path as a file

 private:
  std::filesystem::path root_;
  std::map<std::tuple<std::string, std::int64_t, std::int64_t>, std::string> digests_;
};

struct StageManifest {
  std::string stage;  // "rectify@a_b", "fuse", ...
  std::string tool_version;
  nlohmann::json options;
  std::vector<FileRecord> inputs, outputs;
  nlohmann::json summary = nlohmann::json::object();
  double seconds = 0;
  double peak_rss_mib = 0;

  nlohmann::json to_json() const;
  static std::optional<StageManifest> from_json(const nlohmann::json& j);
};

// Every regular file under `dir` (recursively, sorted), except temporary
// and scratch files (temporary_file_pid, atomic_file.hpp).
std::vector<std::filesystem::path> files_under(const std::filesystem::path& dir);

}  // namespace tessera::stereo::pipeline_detail
