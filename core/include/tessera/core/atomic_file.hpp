// Publishing small files atomically (manifests, JSON summaries, PNGs, KML):
// the bytes are written to "<path>.partial-<pid>", flushed to disk, and
// renamed to <path>, so a reader never sees a half-written file under the
// final name and a crash leaves at most a stray .partial file.
// Errors (cannot create, write or rename) throw InputError naming the file;
// the temporary file is removed on failure.
#pragma once

#include <filesystem>
#include <string_view>

namespace tessera {

void write_file_atomically(const std::filesystem::path& path, std::string_view bytes);

}  // namespace tessera
