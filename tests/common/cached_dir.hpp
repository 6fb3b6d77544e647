// A folder of test fixtures made once per build of the test binary: ctest
// runs each test in a process of its own, so an expensive fixture (a
// synthetic AOI rectified and matched) is kept in the build tree; a marker
// holding the binary's size and time says it is complete and current, and a
// lock serializes tests run in parallel.
#pragma once

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <stdexcept>
#include <string>

namespace tessera::testing {

inline std::string binary_stamp() {
  const std::filesystem::path self = std::filesystem::read_symlink("/proc/self/exe");
  return std::to_string(std::filesystem::file_size(self)) + " " +
         std::to_string(std::filesystem::last_write_time(self).time_since_epoch().count());
}

// Runs make() into dir unless dir holds what this build of the binary made.
inline void cached_dir(const std::filesystem::path& dir, const std::function<void()>& make) {
  namespace fs = std::filesystem;
  fs::create_directories(dir.parent_path());
  const int lock = ::open((dir.string() + ".lock").c_str(), O_CREAT | O_RDWR, 0644);
  if (lock < 0 || ::flock(lock, LOCK_EX) != 0) throw std::runtime_error("cannot lock " + dir.string() + ".lock");
  const std::string stamp = binary_stamp();
  std::string found;
  if (std::ifstream marker(dir / "complete"); marker) std::getline(marker, found);
  if (found != stamp) {
    fs::remove_all(dir);
    fs::create_directories(dir);
    make();
    std::ofstream(dir / "complete") << stamp << "\n";
  }
  ::flock(lock, LOCK_UN);
  ::close(lock);
}

}  // namespace tessera::testing
