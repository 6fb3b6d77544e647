#include "tessera/core/atomic_file.hpp"

#include <fcntl.h>
#include <signal.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <regex>
#include <vector>
#include <string>

#include "tessera/core/error.hpp"

namespace tessera {

namespace fs = std::filesystem;

AtomicFile::AtomicFile(fs::path path)
    : path_(std::move(path)), temporary_(path_.string() + ".partial-" + std::to_string(::getpid())) {}

AtomicFile::~AtomicFile() {
  if (published_) return;
  std::error_code ec;
  fs::remove(temporary_, ec);
}

void AtomicFile::publish() {
  if (published_) return;
  // The data reach the disk before the name does: a crash never leaves a
  // complete-looking file with missing blocks under the final name.
  const int fd = ::open(temporary_.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0)
    fail_input(path_.string(), ": cannot publish: cannot open '", temporary_.string(), "': ", std::strerror(errno));
  if (::fdatasync(fd) != 0) {
    const std::string reason = std::strerror(errno);
    ::close(fd);
    fail_input(path_.string(), ": cannot flush '", temporary_.string(), "': ", reason);
  }
  ::close(fd);
  std::error_code ec;
  fs::rename(temporary_, path_, ec);
  if (ec) fail_input(path_.string(), ": cannot publish (rename from '", temporary_.string(), "'): ", ec.message());
  published_ = true;

  // The rename is an entry in the folder: flushing the folder makes it
  // survive a crash. File systems that cannot flush a folder (EINVAL) order
  // their metadata themselves.
  const fs::path folder = path_.has_parent_path() ? path_.parent_path() : fs::path(".");
  const int dfd = ::open(folder.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd < 0)
    fail_input(path_.string(), ": published, but cannot open its folder '", folder.string(),
               "' to flush it: ", std::strerror(errno));
  if (::fsync(dfd) != 0 && errno != EINVAL) {
    const std::string reason = std::strerror(errno);
    ::close(dfd);
    fail_input(path_.string(), ": published, but flushing its folder '", folder.string(), "' failed: ", reason);
  }
  ::close(dfd);
}

void write_file_atomically(const fs::path& path, std::string_view bytes) {
  AtomicFile out(path);
  const fs::path& tmp = out.temporary();
  const int fd = ::open(tmp.c_str(), O_CREAT | O_TRUNC | O_WRONLY | O_CLOEXEC, 0644);
  if (fd < 0) fail_input(path.string(), ": cannot create '", tmp.string(), "': ", std::strerror(errno));
  const char* p = bytes.data();
  std::size_t left = bytes.size();
  while (left > 0) {
    const ssize_t w = ::write(fd, p, left);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) {
      const std::string reason = w < 0 ? std::strerror(errno) : "no bytes written";
      ::close(fd);
      fail_input(path.string(), ": write to '", tmp.string(), "' failed: ", reason);
    }
    p += w;
    left -= static_cast<std::size_t>(w);
  }
  ::close(fd);
  out.publish();
}

void copy_file_atomically(const fs::path& from, const fs::path& to) {
  AtomicFile out(to);
  std::error_code ec;
  fs::copy_file(from, out.temporary(), fs::copy_options::overwrite_existing, ec);
  if (ec) fail_input(to.string(), ": cannot copy '", from.string(), "' there: ", ec.message());
  out.publish();
}

long temporary_file_pid(const std::string& filename) {
  static const std::regex partial(R"(.*\.partial-(\d{1,9})$)");
  static const std::regex scratch(R"(.*-(\d{1,9})\.chip(\.partial-\d{1,9})?$)");
  std::smatch m;
  if (std::regex_match(filename, m, partial) || std::regex_match(filename, m, scratch)) return std::stol(m[1].str());
  return 0;
}

int remove_stale_temporaries(const fs::path& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return 0;
  std::vector<fs::path> stale;
  for (auto it = fs::recursive_directory_iterator(dir, ec); !ec && it != fs::recursive_directory_iterator();
       it.increment(ec)) {
    if (!it->is_regular_file(ec)) continue;
    const long pid = temporary_file_pid(it->path().filename().string());
    if (pid > 0 && ::kill(static_cast<pid_t>(pid), 0) != 0 && errno == ESRCH) stale.push_back(it->path());
  }
  int removed = 0;
  for (const fs::path& p : stale) removed += fs::remove(p, ec) ? 1 : 0;
  return removed;
}

}  // namespace tessera
