// Atomic publishing of output files (DESIGN.md section 3): a reader never
// sees a half-written file under a final name, and a failed or killed run
// leaves at most a stray temporary file.
//
//  * AtomicFile names the temporary "<path>.partial-<pid>" for an output
//    <path>; the caller (or a library such as GDAL) writes the bytes there by
//    any means: write(), pwrite(), a shared mapping. publish() then makes
//    them durable and gives them the final name: fdatasync() of the file
//    (data and size, the parts a reader needs), rename() over <path>
//    (atomic on POSIX file systems, replacing an old file), fsync() of the
//    folder (so the new name survives a crash). An AtomicFile destroyed
//    without publish() (an error, an exception, an abandoned output)
//    removes its temporary file; it never touches <path>.
//  * write_file_atomically() publishes a byte string (manifests, JSON
//    summaries, PNGs) through an AtomicFile; copy_file_atomically() a copy
//    of a file.
//
// Conventions: the temporary file sits in the final file's folder (rename
// does not cross file systems); the pid in its name keeps concurrent
// processes writing the same output apart, so within one process at most
// one AtomicFile may exist per final path. All writes to the temporary file
// must be done before publish(); descriptors on it may stay open (they
// follow the file to its final name).
// Failure modes: every error (cannot create, write, flush, rename) throws
// InputError naming the final file, and the temporary file is removed when
// the AtomicFile goes away. A folder that cannot be flushed after the rename
// also throws; the file is then already under its final name.
// Tests: tests/core/atomic_file_test.cpp.
#pragma once

#include <filesystem>
#include <string>
#include <string_view>

namespace tessera {

class AtomicFile {
 public:
  // Names the temporary file; creates nothing on disk.
  explicit AtomicFile(std::filesystem::path path);
  // Removes the temporary file unless published (errors ignored).
  ~AtomicFile();
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;

  const std::filesystem::path& path() const { return path_; }            // the final name
  const std::filesystem::path& temporary() const { return temporary_; }  // "<path>.partial-<pid>"
  bool published() const { return published_; }

  // Flushes the temporary file, renames it to path() and flushes the folder.
  // Idempotent once it has succeeded. Throws InputError (see above).
  void publish();

 private:
  std::filesystem::path path_;
  std::filesystem::path temporary_;
  bool published_ = false;
};

// Writes bytes to path through an AtomicFile: path then holds exactly bytes
// (replacing an old file) or, after an InputError, is left as it was.
void write_file_atomically(const std::filesystem::path& path, std::string_view bytes);

// The writer's pid in the name of a temporary file ("<name>.partial-<pid>",
// AtomicFile's) or of a scratch chip ("<name>-<pid>.chip", possibly itself
// ".partial-<pid>": ChipFile::create_scratch's); 0 for any other name.
long temporary_file_pid(const std::string& filename);

// Removes, under `dir` (recursively), the temporary and scratch files of
// processes that are no longer running: what a killed run leaves. Files of
// running processes (this one included) are kept, unless the process started
// after the file was last written (its pid, a dead writer's, was reused:
// /proc/<pid>/stat says when it started); errors are ignored. Returns how
// many were removed.
int remove_stale_temporaries(const std::filesystem::path& dir);

// Copies the file `from` to `to` through an AtomicFile (InputError naming
// either file on failure; `to` is then left as it was).
void copy_file_atomically(const std::filesystem::path& from, const std::filesystem::path& to);

}  // namespace tessera
