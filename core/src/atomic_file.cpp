#include "tessera/core/atomic_file.hpp"

#include <fcntl.h>
#include <signal.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <optional>
#include <regex>
#include <sstream>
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

namespace {

// When process `pid` started (seconds since the epoch, to the second), or
// nullopt when /proc does not say (then it is taken to be the writer).
std::optional<double> process_start_time(long pid) {
  std::ifstream stat("/proc/" + std::to_string(pid) + "/stat");
  std::string line;
  if (!std::getline(stat, line)) return std::nullopt;
  // Fields after the command name (in parentheses, which may hold spaces):
  // the 20th is the start time in clock ticks after boot.
  const std::size_t close = line.rfind(')');
  if (close == std::string::npos) return std::nullopt;
  std::istringstream fields(line.substr(close + 1));
  std::string field;
  for (int k = 0; k < 20 && fields >> field; ++k) {
  }
  if (!fields) return std::nullopt;
  std::ifstream proc_stat("/proc/stat");
  for (std::string key; proc_stat >> key;) {
    if (key == "btime") {
      double boot = 0;
      if (!(proc_stat >> boot)) return std::nullopt;
      return boot + std::stod(field) / static_cast<double>(::sysconf(_SC_CLK_TCK));
    }
    std::getline(proc_stat, key);
  }
  return std::nullopt;
}

// Whether the process named in a temporary file's name may still write it:
// it runs, and it started before the file was last written (a pid of a dead
// writer reused by a newer process does not keep the file).
bool writer_may_run(long pid, const fs::path& file) {
  if (::kill(static_cast<pid_t>(pid), 0) != 0 && errno == ESRCH) return false;
  struct stat st {};
  if (::stat(file.c_str(), &st) != 0) return true;
  const std::optional<double> started = process_start_time(pid);
  const double written = static_cast<double>(st.st_mtim.tv_sec) + 1e-9 * static_cast<double>(st.st_mtim.tv_nsec);
  return !started || *started <= written + 2.0;  // the boot time is to the second
}

}  // namespace

int remove_stale_temporaries(const fs::path& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return 0;
  std::vector<fs::path> stale;
  for (auto it = fs::recursive_directory_iterator(dir, ec); !ec && it != fs::recursive_directory_iterator();
       it.increment(ec)) {
    if (!it->is_regular_file(ec)) continue;
    const long pid = temporary_file_pid(it->path().filename().string());
    if (pid > 0 && !writer_may_run(pid, it->path())) stale.push_back(it->path());
  }
  int removed = 0;
  for (const fs::path& p : stale) removed += fs::remove(p, ec) ? 1 : 0;
  return removed;
}

}  // namespace tessera
