// TileStore: many variable-size tiles (byte blobs) in one file, compressed
// with zstd, each with a CRC-32 of its uncompressed bytes, addressed by a
// 64-bit tile id. For intermediates produced per tile and consumed later:
// disparity tiles, per-tile maps, point clouds.
//
// File layout: a 32-byte header ("TESSTILE", version, flags), records
// appended as they are written (record header: tile id, compressed size, raw
// size, CRC-32 of the raw bytes, CRC-32 of the record header; then the zstd
// frame), and on finish() an index (id, offset, sizes, crc per tile) with a
// footer (index offset, count, CRC-32 of the index, "TESSTEND").
//
// Writing: TileStoreWriter::put() may be called from many threads at once
// (records are appended under a lock after compression, which runs in
// parallel). The file lives under "<path>.partial-<pid>" until finish()
// publishes it (an AtomicFile, atomic_file.hpp: flush, rename, flush of the
// folder); a writer destroyed without finish() removes it. Writing the
// same id twice is an InputError.
// Reading: TileStoreReader::get(id) is random access and thread-safe; a
// corrupt record, index or footer (bad CRC, impossible sizes, truncation)
// throws InputError naming the file and the tile.
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <span>
#include <vector>

namespace tessera {

class TileStoreWriter {
 public:
  // level: zstd compression level (1 = fast .. 19 = small).
  explicit TileStoreWriter(const std::filesystem::path& path, int level = 3);
  ~TileStoreWriter();
  TileStoreWriter(const TileStoreWriter&) = delete;
  TileStoreWriter& operator=(const TileStoreWriter&) = delete;

  void put(std::int64_t tile_id, std::span<const std::byte> data);
  void finish();  // writes the index and publishes the file

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

class TileStoreReader {
 public:
  explicit TileStoreReader(const std::filesystem::path& path);
  ~TileStoreReader();
  TileStoreReader(const TileStoreReader&) = delete;
  TileStoreReader& operator=(const TileStoreReader&) = delete;

  bool contains(std::int64_t tile_id) const;
  std::vector<std::int64_t> ids() const;  // ascending
  std::vector<std::byte> get(std::int64_t tile_id) const;  // InputError if absent or corrupt

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace tessera
