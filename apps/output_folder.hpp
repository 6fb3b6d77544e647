// The manifest of a command's output folder: `tessera.json`, written after
// the command's last output, so that a folder tells whether it is complete
// and which of its files the command wrote.
//
//   OutputFolder folder(out, {inputs...});   before the first output
//   ... write the outputs ...
//   folder.commit();                          after the last one
//
// The constructor removes the folder's previous manifest (a folder being
// rewritten, or left by a killed rerun with other options, has none: its
// files may mix two runs) and the temporaries of dead processes
// (remove_stale_temporaries). commit() publishes (write_file_atomically)
//   {"tool": "tessera", "version": tool_version(),
//    "command": the process's command line (argv), "cwd": its folder,
//    "inputs": [{"path", "bytes", "modified_unix_s"}, ...]   (a folder: {"path", "folder": true};
//              no digests: an input may be a whole scene the command read a window of),
//    "files": [{"path", "bytes", "digest"}, ...]    every regular file under the folder
//                                                   written since the constructor,
//    "older_files": [path, ...]                     files under it this command did not
//                                                   write (an earlier command's: not its outputs),
//    "completed_utc": ISO 8601}
// Paths of "files" and "older_files" are relative to the folder; inputs as
// given. "Written since" compares modification times with the kernel's own
// coarse clock at construction (the clock file times come from).
// Failure modes: an unreadable file while listing, or a manifest that cannot
// be written, throws InputError naming it. Tested by tests/cli_safety_test.sh.
#pragma once

#include <ctime>
#include <filesystem>
#include <string>
#include <vector>

namespace tessera::app {

// The manifest's name inside an output folder.
inline constexpr const char* kFolderManifest = "tessera.json";

class OutputFolder {
 public:
  // `inputs`: the command's input files or folders (empty strings ignored).
  OutputFolder(std::filesystem::path folder, std::vector<std::string> inputs);
  void commit();

 private:
  std::filesystem::path folder_;
  std::vector<std::string> inputs_;
  std::timespec started_{};
};

}  // namespace tessera::app
