#include "tessera/core/tile_store.hpp"

#include <fcntl.h>
#include <unistd.h>
#include <zstd.h>

#include <algorithm>
#include <boost/crc.hpp>
#include <cstring>
#include <map>
#include <mutex>
#include <string>

#include "tessera/core/atomic_file.hpp"
#include "tessera/core/error.hpp"

namespace tessera {

namespace fs = std::filesystem;

namespace {

constexpr char kMagic[8] = {'T', 'E', 'S', 'S', 'T', 'I', 'L', 'E'};
constexpr char kEndMagic[8] = {'T', 'E', 'S', 'S', 'T', 'E', 'N', 'D'};
constexpr std::uint32_t kVersion = 1;
// Sanity bound on one tile's uncompressed size (a 5000 x 5000 f64 tile is 200 MB).
constexpr std::uint64_t kMaxRawBytes = std::uint64_t{1} << 36;

struct FileHeader {
  char magic[8];
  std::uint32_t version;
  std::uint32_t flags;
  std::uint64_t reserved[2];
};
static_assert(sizeof(FileHeader) == 32);

struct RecordHeader {
  std::int64_t tile_id;
  std::uint64_t compressed_bytes;
  std::uint64_t raw_bytes;
  std::uint32_t raw_crc;
  std::uint32_t header_crc;  // CRC-32 of the fields above
};
static_assert(sizeof(RecordHeader) == 32);

struct IndexEntry {
  std::int64_t tile_id;
  std::uint64_t offset;  // of the RecordHeader
  std::uint64_t compressed_bytes;
  std::uint64_t raw_bytes;
  std::uint32_t raw_crc;
  std::uint32_t reserved;
};
static_assert(sizeof(IndexEntry) == 40);

struct Footer {
  std::uint64_t index_offset;
  std::uint64_t count;
  std::uint32_t index_crc;
  std::uint32_t reserved;
  char magic[8];
};
static_assert(sizeof(Footer) == 32);

std::uint32_t crc32(const void* data, std::size_t n) {
  boost::crc_32_type crc;
  crc.process_bytes(data, n);
  return crc.checksum();
}

void write_all(int fd, const void* data, std::size_t n, std::uint64_t offset, const fs::path& path) {
  const auto* p = static_cast<const char*>(data);
  while (n > 0) {
    const ssize_t w = ::pwrite(fd, p, n, static_cast<off_t>(offset));
    if (w < 0) {
      if (errno == EINTR) continue;
      fail_input(path.string(), ": write failed: ", std::strerror(errno));
    }
    p += w;
    n -= static_cast<std::size_t>(w);
    offset += static_cast<std::uint64_t>(w);
  }
}

bool read_all(int fd, void* data, std::size_t n, std::uint64_t offset) {
  auto* p = static_cast<char*>(data);
  while (n > 0) {
    const ssize_t r = ::pread(fd, p, n, static_cast<off_t>(offset));
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0) return false;
    p += r;
    n -= static_cast<std::size_t>(r);
    offset += static_cast<std::uint64_t>(r);
  }
  return true;
}

}  // namespace

struct TileStoreWriter::Impl {
  explicit Impl(const fs::path& path) : out(path) {}
  AtomicFile out;  // removes the temporary file unless finish() published it
  int fd = -1;
  int level = 3;
  std::mutex mutex;
  std::uint64_t end = sizeof(FileHeader);
  std::map<std::int64_t, IndexEntry> index;
  // Closed here, not in ~TileStoreWriter: a constructor that throws after
  // the open (a full disk) never runs the writer's destructor.
  ~Impl() {
    if (fd >= 0) ::close(fd);
  }
};

TileStoreWriter::TileStoreWriter(const fs::path& path, int level) : impl_(std::make_unique<Impl>(path)) {
  if (level < 1 || level > ZSTD_maxCLevel())
    fail_input(path.string(), ": zstd level must be in 1..", ZSTD_maxCLevel(), ", got ", level);
  impl_->level = level;
  impl_->fd = ::open(impl_->out.temporary().c_str(), O_CREAT | O_TRUNC | O_RDWR | O_CLOEXEC, 0644);
  if (impl_->fd < 0) fail_input(impl_->out.temporary().string(), ": cannot create tile store: ", std::strerror(errno));
  FileHeader h{};
  std::memcpy(h.magic, kMagic, sizeof kMagic);
  h.version = kVersion;
  write_all(impl_->fd, &h, sizeof h, 0, impl_->out.temporary());
}

TileStoreWriter::~TileStoreWriter() = default;

void TileStoreWriter::put(std::int64_t tile_id, std::span<const std::byte> data) {
  if (impl_->out.published()) fail_input(impl_->out.path().string(), ": tile store already finished");
  // Compression runs outside the lock, so writers compress in parallel.
  std::vector<char> frame(ZSTD_compressBound(data.size()));
  const std::size_t n = ZSTD_compress(frame.data(), frame.size(), data.data(), data.size(), impl_->level);
  if (ZSTD_isError(n)) fail_input(impl_->out.path().string(), ": zstd compression of tile ", tile_id, " failed: ",
                                  ZSTD_getErrorName(n));
  RecordHeader rec{tile_id, n, data.size(), crc32(data.data(), data.size()), 0};
  rec.header_crc = crc32(&rec, offsetof(RecordHeader, header_crc));

  std::uint64_t offset;
  {
    std::lock_guard lock(impl_->mutex);
    if (impl_->index.count(tile_id))
      fail_input(impl_->out.path().string(), ": tile ", tile_id, " written twice");
    offset = impl_->end;
    impl_->end += sizeof rec + n;
    impl_->index[tile_id] = IndexEntry{tile_id, offset, n, data.size(), rec.raw_crc, 0};
  }
  // Disjoint ranges: pwrite needs no lock.
  write_all(impl_->fd, &rec, sizeof rec, offset, impl_->out.temporary());
  write_all(impl_->fd, frame.data(), n, offset + sizeof rec, impl_->out.temporary());
}

void TileStoreWriter::finish() {
  if (impl_->out.published()) return;
  std::lock_guard lock(impl_->mutex);
  std::vector<IndexEntry> entries;
  entries.reserve(impl_->index.size());
  for (const auto& [id, e] : impl_->index) entries.push_back(e);
  const std::size_t index_bytes = entries.size() * sizeof(IndexEntry);
  Footer f{};
  f.index_offset = impl_->end;
  f.count = entries.size();
  f.index_crc = crc32(entries.data(), index_bytes);
  std::memcpy(f.magic, kEndMagic, sizeof kEndMagic);
  write_all(impl_->fd, entries.data(), index_bytes, impl_->end, impl_->out.temporary());
  write_all(impl_->fd, &f, sizeof f, impl_->end + index_bytes, impl_->out.temporary());
  ::close(impl_->fd);
  impl_->fd = -1;
  impl_->out.publish();
}

struct TileStoreReader::Impl {
  fs::path path;
  int fd = -1;
  std::map<std::int64_t, IndexEntry> index;
  // Here, not in ~TileStoreReader: a constructor that refuses the file
  // destroys its Impl without ever running the reader's destructor.
  ~Impl() {
    if (fd >= 0) ::close(fd);
  }
};

TileStoreReader::TileStoreReader(const fs::path& path) : impl_(std::make_unique<Impl>()) {
  const std::string name = path.string();
  impl_->path = path;
  impl_->fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (impl_->fd < 0) fail_input(name, ": cannot open tile store: ", std::strerror(errno));
  const off_t size = ::lseek(impl_->fd, 0, SEEK_END);
  FileHeader h{};
  if (size < static_cast<off_t>(sizeof(FileHeader) + sizeof(Footer)) || !read_all(impl_->fd, &h, sizeof h, 0))
    fail_input(name, ": truncated tile store (", size, " bytes)");
  if (std::memcmp(h.magic, kMagic, sizeof kMagic) != 0) fail_input(name, ": not a Tessera tile store (bad magic)");
  if (h.version != kVersion) fail_input(name, ": unsupported tile store version ", h.version);
  Footer f{};
  if (!read_all(impl_->fd, &f, sizeof f, static_cast<std::uint64_t>(size) - sizeof f) ||
      std::memcmp(f.magic, kEndMagic, sizeof kEndMagic) != 0)
    fail_input(name, ": tile store has no valid footer (truncated or never finished)");
  const std::uint64_t index_bytes = f.count * sizeof(IndexEntry);
  // Every sum below is checked without overflow: the footer's fields are untrusted.
  const auto file_bytes = static_cast<std::uint64_t>(size);
  if (f.count > (std::uint64_t{1} << 32) || f.index_offset < sizeof(FileHeader) || f.index_offset > file_bytes ||
      file_bytes - f.index_offset != index_bytes + sizeof f)
    fail_input(name, ": corrupt tile store footer (index offset ", f.index_offset, ", ", f.count, " tiles)");
  std::vector<IndexEntry> entries(f.count);
  if (!read_all(impl_->fd, entries.data(), index_bytes, f.index_offset))
    fail_input(name, ": cannot read tile store index");
  if (crc32(entries.data(), index_bytes) != f.index_crc) fail_input(name, ": corrupt tile store index (CRC mismatch)");
  for (const auto& e : entries) {
    if (e.offset > f.index_offset || f.index_offset - e.offset < sizeof(RecordHeader) ||
        e.compressed_bytes > f.index_offset - e.offset - sizeof(RecordHeader) || e.raw_bytes > kMaxRawBytes)
      fail_input(name, ": corrupt tile store index entry for tile ", e.tile_id);
    impl_->index[e.tile_id] = e;
  }
}

TileStoreReader::~TileStoreReader() = default;

bool TileStoreReader::contains(std::int64_t tile_id) const { return impl_->index.count(tile_id) > 0; }

std::vector<std::int64_t> TileStoreReader::ids() const {
  std::vector<std::int64_t> out;
  for (const auto& [id, e] : impl_->index) out.push_back(id);
  return out;
}

std::vector<std::byte> TileStoreReader::get(std::int64_t tile_id) const {
  const std::string name = impl_->path.string();
  auto it = impl_->index.find(tile_id);
  if (it == impl_->index.end()) fail_input(name, ": no tile ", tile_id, " in the tile store");
  const IndexEntry& e = it->second;
  RecordHeader rec{};
  if (!read_all(impl_->fd, &rec, sizeof rec, e.offset)) fail_input(name, ": cannot read tile ", tile_id);
  if (rec.header_crc != crc32(&rec, offsetof(RecordHeader, header_crc)) || rec.tile_id != tile_id ||
      rec.compressed_bytes != e.compressed_bytes || rec.raw_bytes != e.raw_bytes || rec.raw_crc != e.raw_crc)
    fail_input(name, ": corrupt record header for tile ", tile_id);
  std::vector<char> frame(e.compressed_bytes);
  if (!read_all(impl_->fd, frame.data(), frame.size(), e.offset + sizeof rec))
    fail_input(name, ": truncated data for tile ", tile_id);
  std::vector<std::byte> raw(e.raw_bytes);
  const std::size_t n = ZSTD_decompress(raw.data(), raw.size(), frame.data(), frame.size());
  if (ZSTD_isError(n) || n != e.raw_bytes)
    fail_input(name, ": corrupt compressed data for tile ", tile_id,
               ZSTD_isError(n) ? std::string(" (") + ZSTD_getErrorName(n) + ")" : std::string());
  if (crc32(raw.data(), raw.size()) != e.raw_crc) fail_input(name, ": checksum mismatch for tile ", tile_id);
  return raw;
}

}  // namespace tessera
