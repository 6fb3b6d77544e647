// AtomicFile and write_file_atomically: only complete files appear under a
// final name; abandoned or failed outputs leave nothing behind.
#include "tessera/core/atomic_file.hpp"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "temp_dir.hpp"
#include "tessera/core/error.hpp"

namespace tessera {
namespace {

namespace fs = std::filesystem;

std::string contents(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

void write_text(const fs::path& p, const std::string& text) {
  std::ofstream out(p, std::ios::binary);
  out << text;
}

std::vector<std::string> entries(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

}  // namespace

TEST(AtomicFile, NamesTheTemporaryBesideTheOutputAndCreatesNothing) {
  testing::TempDir dir("atomic");
  const AtomicFile f(dir / "out.tif");
  EXPECT_EQ(f.path(), dir / "out.tif");
  EXPECT_EQ(f.temporary(), dir / ("out.tif.partial-" + std::to_string(::getpid())));
  EXPECT_FALSE(f.published());
  EXPECT_TRUE(entries(dir.path()).empty());
}

TEST(AtomicFile, PublishesTheCompleteFileOnly) {
  testing::TempDir dir("atomic");
  const fs::path path = dir / "out.bin";
  write_text(path, "old");
  {
    AtomicFile f(path);
    std::ofstream out(f.temporary(), std::ios::binary);
    out << "first half, ";
    out.flush();
    // A reader sees the old file, whole, until publish().
    EXPECT_EQ(contents(path), "old");
    out << "second half";
    out.close();
    EXPECT_EQ(contents(path), "old");
    f.publish();
    EXPECT_TRUE(f.published());
    EXPECT_EQ(contents(path), "first half, second half");
    f.publish();  // idempotent
  }
  EXPECT_EQ(contents(path), "first half, second half") << "a published file is kept";
  EXPECT_EQ(entries(dir.path()), std::vector<std::string>{"out.bin"}) << "a temporary file was left behind";
}

TEST(AtomicFile, OpenDescriptorsFollowTheFileToItsFinalName) {
  // ChipFile keeps its descriptor and mapping across commit().
  testing::TempDir dir("atomic");
  const fs::path path = dir / "chip";
  AtomicFile f(path);
  const int fd = ::open(f.temporary().c_str(), O_CREAT | O_TRUNC | O_RDWR | O_CLOEXEC, 0644);
  ASSERT_GE(fd, 0);
  ASSERT_EQ(::pwrite(fd, "abc", 3, 0), 3);
  f.publish();
  ASSERT_EQ(::pwrite(fd, "XYZ", 3, 3), 3);
  ::close(fd);
  EXPECT_EQ(contents(path), "abcXYZ");
}

TEST(AtomicFile, AnAbandonedOutputLeavesNothing) {
  testing::TempDir dir("atomic");
  const fs::path fresh = dir / "fresh.bin", replaced = dir / "replaced.bin";
  write_text(replaced, "old");
  {
    AtomicFile a(fresh), b(replaced);
    write_text(a.temporary(), "half");
    write_text(b.temporary(), "half");
    EXPECT_TRUE(fs::exists(a.temporary()));
  }  // destroyed without publish(): an error or an exception on the way
  EXPECT_FALSE(fs::exists(fresh));
  EXPECT_EQ(contents(replaced), "old") << "an abandoned output must not touch the final name";
  EXPECT_EQ(entries(dir.path()), std::vector<std::string>{"replaced.bin"});

  // Thrown through: the same.
  try {
    AtomicFile c(fresh);
    write_text(c.temporary(), "half");
    throw InputError("failed half-way");
  } catch (const InputError&) {
  }
  EXPECT_EQ(entries(dir.path()), std::vector<std::string>{"replaced.bin"});
}

TEST(AtomicFile, FailuresNameTheFileAndLeaveNothing) {
  testing::TempDir dir("atomic");
  // Nothing was written under the temporary name.
  {
    AtomicFile f(dir / "never-written.bin");
    try {
      f.publish();
      FAIL() << "published a file that does not exist";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("never-written.bin"), std::string::npos) << e.what();
    }
    EXPECT_FALSE(f.published());
  }
  // The rename fails: the final name is a folder that is not empty.
  const fs::path blocked = dir / "blocked";
  fs::create_directories(blocked / "inside");
  {
    AtomicFile f(blocked);
    write_text(f.temporary(), "bytes");
    try {
      f.publish();
      FAIL() << "renamed over a non-empty folder";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("blocked"), std::string::npos) << e.what();
    }
    EXPECT_FALSE(f.published());
  }
  EXPECT_TRUE(fs::is_directory(blocked / "inside")) << "the final name must be left as it was";
  EXPECT_EQ(entries(dir.path()), std::vector<std::string>{"blocked"}) << "a temporary file was left behind";
}

TEST(WriteFileAtomically, ReplacesWholeFilesOnly) {
  testing::TempDir dir("atomic");
  const auto path = dir / "a.json";
  write_file_atomically(path, "{\"x\": 1}\n");
  write_file_atomically(path, "{\"x\": 2}\n");  // replaces
  EXPECT_EQ(contents(path), "{\"x\": 2}\n");
  write_file_atomically(dir / "empty", "");
  EXPECT_TRUE(fs::exists(dir / "empty"));
  EXPECT_EQ(fs::file_size(dir / "empty"), 0u);
  EXPECT_EQ(entries(dir.path()), (std::vector<std::string>{"a.json", "empty"})) << "a temporary file was left behind";
}

TEST(WriteFileAtomically, FailuresNameTheFileAndLeaveNothing) {
  testing::TempDir dir("atomic");
  try {
    write_file_atomically(dir / "no-such-folder" / "b.json", "x");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("b.json"), std::string::npos) << e.what();
  }
  fs::create_directories(dir / "c.json" / "inside");
  try {
    write_file_atomically(dir / "c.json", "x");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("c.json"), std::string::npos) << e.what();
  }
  EXPECT_EQ(entries(dir.path()), std::vector<std::string>{"c.json"}) << "a temporary file was left behind";
}

TEST(StaleTemporaries, OnlyDeadWritersFilesGo) {
  EXPECT_EQ(temporary_file_pid("dsm.tif.partial-4242"), 4242);
  EXPECT_EQ(temporary_file_pid("disparity.tif.disparity-77.chip"), 77);
  EXPECT_EQ(temporary_file_pid("disparity.tif.disparity-77.chip.partial-77"), 77);
  EXPECT_EQ(temporary_file_pid("dsm.tif"), 0);
  EXPECT_EQ(temporary_file_pid("partial-12"), 0);
  EXPECT_EQ(temporary_file_pid("a.chip"), 0);

  // A pid that no longer runs: a child that has exited and been reaped.
  const pid_t child = ::fork();
  if (child == 0) ::_exit(0);
  ASSERT_GT(child, 0);
  int status = 0;
  ::waitpid(child, &status, 0);
  testing::TempDir dir("stale");
  fs::create_directories(dir / "sub");
  const std::string dead = std::to_string(child), alive = std::to_string(::getpid());
  for (const std::string& name : std::vector<std::string>{"a.tif.partial-" + dead, "sub/b.tif.heights-" + dead + ".chip", "c.tif.partial-" + alive,
                                  "d.tif", "sub/e.json"})
    std::ofstream(dir.path() / name) << "x";
  EXPECT_EQ(remove_stale_temporaries(dir.path()), 2);
  EXPECT_EQ(entries(dir.path()), (std::vector<std::string>{"c.tif.partial-" + alive, "d.tif", "sub"}));
  EXPECT_EQ(entries(dir.path() / "sub"), std::vector<std::string>{"e.json"});
  EXPECT_EQ(remove_stale_temporaries(dir / "missing"), 0);

  // A running pid reused after its file's writer died: the file was last
  // written before the process holding the pid now started.
  const fs::path reused = dir.path() / ("f.tif.partial-" + alive);
  std::ofstream(reused) << "x";
  const struct timespec long_ago[2] = {{946684800, 0}, {946684800, 0}};  // 2000-01-01
  ASSERT_EQ(::utimensat(AT_FDCWD, reused.c_str(), long_ago, 0), 0);
  EXPECT_EQ(remove_stale_temporaries(dir.path()), 1);
  EXPECT_FALSE(fs::exists(reused));
  EXPECT_TRUE(fs::exists(dir.path() / ("c.tif.partial-" + alive)));  // written since this process started
}

}  // namespace tessera
