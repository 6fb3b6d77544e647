#include "tessera/core/chip_file.hpp"

#include <fcntl.h>
#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <bit>
#include <boost/interprocess/file_mapping.hpp>
#include <boost/interprocess/mapped_region.hpp>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>

namespace tessera {

static_assert(std::endian::native == std::endian::little, "chip files are little-endian; big-endian hosts unsupported");

namespace bip = boost::interprocess;
namespace fs = std::filesystem;

namespace {

constexpr char kMagic[8] = {'T', 'E', 'S', 'S', 'C', 'H', 'I', 'P'};
constexpr std::uint32_t kVersion = 1;
constexpr i64 kHeaderBytes = 128;
constexpr i64 kDataAlignment = 4096;
constexpr i64 kMaxBlockSide = 1 << 16;
constexpr int kMaxBands = 1 << 16;

// On-disk header, fixed 128 bytes; checksum covers bytes [0, 120).
struct RawHeader {
  char magic[8];
  std::uint32_t version;
  std::uint8_t type;
  std::uint8_t has_nodata;
  std::uint16_t reserved0;
  std::uint32_t bands;
  std::uint32_t reserved1;
  std::int64_t width;
  std::int64_t height;
  std::int64_t block_width;
  std::int64_t block_height;
  double nodata;
  std::int64_t metadata_bytes;
  std::int64_t data_offset;
  std::int64_t file_size;
  std::uint8_t reserved2[32];
  std::uint64_t checksum;
};
static_assert(sizeof(RawHeader) == kHeaderBytes);

std::uint64_t fnv1a(const void* data, std::size_t n) {
  const auto* p = static_cast<const unsigned char*>(data);
  std::uint64_t h = 1469598103934665603ULL;
  for (std::size_t i = 0; i < n; ++i) {
    h ^= p[i];
    h *= 1099511628211ULL;
  }
  return h;
}

std::uint64_t header_checksum(const RawHeader& h) { return fnv1a(&h, offsetof(RawHeader, checksum)); }

i64 align_up(i64 v, i64 a) { return (v + a - 1) / a * a; }

std::string serialize_metadata(const Metadata& md, const fs::path& path) {
  std::string out;
  for (const auto& [k, v] : md) {
    if (k.empty() || k.find('=') != std::string::npos || k.find('\n') != std::string::npos)
      fail_input(path.string(), ": metadata key '", k, "' must be non-empty without '=' or newlines");
    if (v.find('\n') != std::string::npos)
      fail_input(path.string(), ": metadata value of '", k, "' must not contain newlines");
    out += k;
    out += '=';
    out += v;
    out += '\n';
  }
  return out;
}

Metadata parse_metadata(const std::string& text, const fs::path& path) {
  Metadata md;
  std::size_t pos = 0;
  while (pos < text.size()) {
    const std::size_t end = text.find('\n', pos);
    if (end == std::string::npos) fail_input(path.string(), ": corrupt chip metadata (unterminated line)");
    const std::string line = text.substr(pos, end - pos);
    const std::size_t eq = line.find('=');
    if (eq == std::string::npos || eq == 0) fail_input(path.string(), ": corrupt chip metadata line '", line, "'");
    md.emplace_back(line.substr(0, eq), line.substr(eq + 1));
    pos = end + 1;
  }
  return md;
}

void validate_info(const ChipInfo& info, const fs::path& path) {
  const std::string name = path.string();
  if (info.width <= 0 || info.height <= 0)
    fail_input(name, ": chip size must be positive, got ", info.width, " x ", info.height);
  if (info.width > (i64{1} << 40) || info.height > (i64{1} << 40))
    fail_input(name, ": chip size ", info.width, " x ", info.height, " above the supported 2^40 per side");
  if (info.bands < 1 || info.bands > kMaxBands)
    fail_input(name, ": band count must be in 1..", kMaxBands, ", got ", info.bands);
  if (!is_valid_pixel_type(static_cast<std::uint8_t>(info.type)))
    fail_input(name, ": invalid pixel type tag ", static_cast<int>(info.type));
  if (info.block_width < 1 || info.block_height < 1 || info.block_width > kMaxBlockSide ||
      info.block_height > kMaxBlockSide)
    fail_input(name, ": block size must be in 1..", kMaxBlockSide, " per side, got ", info.block_width, " x ",
               info.block_height);
}

void throw_errno(const std::string& what, const fs::path& path) {
  fail_input(path.string(), ": ", what, ": ", std::strerror(errno));
}

}  // namespace

std::optional<std::string> find_metadata(const Metadata& md, const std::string& key) {
  for (const auto& [k, v] : md)
    if (k == key) return v;
  return std::nullopt;
}

struct ChipFile::Impl {
  bip::file_mapping mapping;
  int fd = -1;  // for writes (pwrite), -1 when read-only
  ~Impl() {
    if (fd >= 0) ::close(fd);
  }
};

ChipFile::ChipFile(fs::path path, fs::path file_path, ChipInfo info, bool writable, bool pending)
    : path_(std::move(path)), file_path_(std::move(file_path)), info_(std::move(info)), writable_(writable),
      pending_(pending) {
  block_cols_ = (info_.width + info_.block_width - 1) / info_.block_width;
  block_rows_ = (info_.height + info_.block_height - 1) / info_.block_height;
  block_bytes_ = info_.block_width * info_.block_height * static_cast<i64>(pixel_size(info_.type));
}

ChipFile::~ChipFile() {
  impl_.reset();
  if (pending_) {
    std::error_code ec;
    fs::remove(file_path_, ec);  // an uncommitted chip never survives under any name
  }
}

std::unique_ptr<ChipFile> ChipFile::create(const fs::path& path, const ChipInfo& requested) {
  validate_info(requested, path);
  // Blocks never larger than the chip: small chips stay small on disk.
  ChipInfo info = requested;
  info.block_width = std::min(info.block_width, info.width);
  info.block_height = std::min(info.block_height, info.height);
  const std::string md = serialize_metadata(info.metadata, path);
  const fs::path tmp = path.string() + ".partial-" + std::to_string(::getpid());

  auto chip = std::unique_ptr<ChipFile>(new ChipFile(path, tmp, info, true, true));
  RawHeader h{};
  std::memcpy(h.magic, kMagic, sizeof kMagic);
  h.version = kVersion;
  h.type = static_cast<std::uint8_t>(info.type);
  h.has_nodata = info.nodata.has_value();
  h.bands = static_cast<std::uint32_t>(info.bands);
  h.width = info.width;
  h.height = info.height;
  h.block_width = info.block_width;
  h.block_height = info.block_height;
  h.nodata = info.nodata.value_or(0.0);
  h.metadata_bytes = static_cast<i64>(md.size());
  h.data_offset = align_up(kHeaderBytes + h.metadata_bytes, kDataAlignment);
  h.file_size = h.data_offset + static_cast<i64>(info.bands) * chip->block_rows_ * chip->block_cols_ * chip->block_bytes_;
  h.checksum = header_checksum(h);
  chip->data_offset_ = h.data_offset;

  if (path.has_parent_path() && !fs::exists(path.parent_path()))
    fail_input(path.string(), ": cannot create chip: folder ", path.parent_path().string(), " does not exist");
  const int fd = ::open(tmp.c_str(), O_CREAT | O_TRUNC | O_RDWR | O_CLOEXEC, 0644);
  if (fd < 0) throw_errno("cannot create chip file", tmp);
  auto close_fail = [&](const char* what) {
    const int saved = errno;
    ::close(fd);
    std::error_code ec;
    fs::remove(tmp, ec);
    errno = saved;
    throw_errno(what, tmp);
  };
  if (::ftruncate(fd, h.file_size) != 0) close_fail("cannot size chip file");
  // Allocate the blocks now, in one extent operation: otherwise every first
  // write to a page of the mapping allocates file blocks inside a page fault.
  // Filesystems without fallocate keep a sparse file, which also works.
  if (::fallocate(fd, 0, 0, h.file_size) != 0 && errno != EOPNOTSUPP && errno != ENOSYS) {
    if (errno == ENOSPC) close_fail("not enough disk space for the chip");
  }
  if (::pwrite(fd, &h, sizeof h, 0) != static_cast<ssize_t>(sizeof h)) close_fail("cannot write chip header");
  if (!md.empty() && ::pwrite(fd, md.data(), md.size(), kHeaderBytes) != static_cast<ssize_t>(md.size()))
    close_fail("cannot write chip metadata");
  ::close(fd);
  try {
    chip->impl_ = std::make_unique<Impl>();
    chip->impl_->mapping = bip::file_mapping(tmp.c_str(), bip::read_write);
  } catch (const bip::interprocess_exception& e) {
    fail_input(tmp.string(), ": cannot map chip file: ", e.what());
  }
  chip->impl_->fd = ::open(tmp.c_str(), O_RDWR | O_CLOEXEC);
  if (chip->impl_->fd < 0) throw_errno("cannot open chip file for writing", tmp);
  return chip;
}

std::unique_ptr<ChipFile> ChipFile::open(const fs::path& path, Access access) {
  const std::string name = path.string();
  std::error_code ec;
  if (!fs::exists(path, ec)) fail_input(name, ": no such chip file");
  if (!fs::is_regular_file(path, ec)) fail_input(name, ": not a regular file");
  const auto actual_size = static_cast<i64>(fs::file_size(path, ec));
  if (ec) fail_input(name, ": cannot read file size: ", ec.message());
  if (actual_size < kHeaderBytes)
    fail_input(name, ": truncated chip file: ", actual_size, " bytes, smaller than the ", kHeaderBytes,
               "-byte header");
  std::ifstream in(path, std::ios::binary);
  if (!in) fail_input(name, ": cannot open for reading");
  RawHeader h{};
  in.read(reinterpret_cast<char*>(&h), sizeof h);
  if (!in) fail_input(name, ": cannot read chip header");
  if (std::memcmp(h.magic, kMagic, sizeof kMagic) != 0)
    fail_input(name, ": not a Tessera chip file (bad magic)");
  if (h.version != kVersion)
    fail_input(name, ": unsupported chip format version ", h.version, " (this build reads version ", kVersion, ")");
  if (h.checksum != header_checksum(h)) fail_input(name, ": corrupt chip header (checksum mismatch)");
  if (!is_valid_pixel_type(h.type)) fail_input(name, ": corrupt chip header: pixel type tag ", int(h.type));

  ChipInfo info;
  info.width = h.width;
  info.height = h.height;
  info.bands = static_cast<int>(h.bands);
  info.type = static_cast<PixelType>(h.type);
  info.block_width = h.block_width;
  info.block_height = h.block_height;
  if (h.has_nodata) info.nodata = h.nodata;
  validate_info(info, path);
  if (h.metadata_bytes < 0 || h.data_offset < kHeaderBytes + h.metadata_bytes || h.data_offset % kDataAlignment)
    fail_input(name, ": corrupt chip header: metadata/data offsets");

  auto chip = std::unique_ptr<ChipFile>(
      new ChipFile(path, path, info, access == Access::ReadWrite, false));
  const i64 expected = h.data_offset + static_cast<i64>(info.bands) * chip->block_rows_ * chip->block_cols_ *
                                           chip->block_bytes_;
  if (h.file_size != expected) fail_input(name, ": corrupt chip header: file size field ", h.file_size,
                                          " does not match the layout (", expected, " bytes)");
  if (actual_size < expected)
    fail_input(name, ": truncated chip file: ", actual_size, " bytes, the header needs ", expected);
  std::string md(static_cast<std::size_t>(h.metadata_bytes), '\0');
  in.seekg(kHeaderBytes);
  in.read(md.data(), static_cast<std::streamsize>(md.size()));
  if (!in) fail_input(name, ": truncated chip metadata");
  chip->info_.metadata = parse_metadata(md, path);
  chip->data_offset_ = h.data_offset;
  try {
    chip->impl_ = std::make_unique<Impl>();
    chip->impl_->mapping =
        bip::file_mapping(path.c_str(), access == Access::ReadWrite ? bip::read_write : bip::read_only);
  } catch (const bip::interprocess_exception& e) {
    fail_input(name, ": cannot map chip file: ", e.what());
  }
  if (access == Access::ReadWrite) {
    chip->impl_->fd = ::open(path.c_str(), O_RDWR | O_CLOEXEC);
    if (chip->impl_->fd < 0) throw_errno("cannot open chip file for writing", path);
  }
  return chip;
}

void ChipFile::commit() {
  if (!pending_) return;
  const int fd = ::open(file_path_.c_str(), O_RDWR | O_CLOEXEC);
  if (fd < 0) throw_errno("cannot reopen chip to commit", file_path_);
  // Data reach the disk before the name does: a crash never leaves a
  // complete-looking chip with missing blocks.
  if (::fdatasync(fd) != 0) {
    ::close(fd);
    throw_errno("cannot flush chip", file_path_);
  }
  ::close(fd);
  std::error_code ec;
  fs::rename(file_path_, path_, ec);
  if (ec) fail_input(path_.string(), ": cannot publish chip (rename from ", file_path_.string(), "): ", ec.message());
  file_path_ = path_;
  pending_ = false;
}

i64 ChipFile::mapped_bytes(const Rect& window) const {
  // transfer() maps one block row of the window at a time.
  const Rect w = window.intersect(info_.extent());
  if (w.empty()) return 0;
  const i64 bx0 = w.x / info_.block_width, bx1 = (w.right() - 1) / info_.block_width;
  return (bx1 - bx0 + 1) * block_bytes_;
}

void ChipFile::read(int band, const Rect& window, const AnyView& dst) const {
  transfer(band, window, dst, false);
}

void ChipFile::write(int band, const AnyView& src) {
  if (!writable_) fail_input(path_.string(), ": chip opened read-only, cannot write");
  transfer(band, src.rect, src, true);
}

void ChipFile::transfer(int band, const Rect& window, const AnyView& view, bool to_file) const {
  TESSERA_ASSERT(band >= 0 && band < info_.bands, path_.string(), ": band ", band, " of ", info_.bands);
  TESSERA_ASSERT(view.type == info_.type, path_.string(), ": view of ", pixel_type_name(view.type), " for a chip of ",
                 pixel_type_name(info_.type));
  TESSERA_ASSERT(view.rect == window, "window ", window, " vs view ", view.rect);
  if (!info_.extent().contains(window))
    fail_input(path_.string(), ": access window ", to_string(window), " outside the chip of ", info_.width, " x ",
               info_.height);
  if (window.empty()) return;
  const i64 bw = info_.block_width, bh = info_.block_height;
  const i64 bx0 = window.x / bw, bx1 = (window.right() - 1) / bw;
  const i64 by0 = window.y / bh, by1 = (window.bottom() - 1) / bh;
  const std::size_t psize = pixel_size(info_.type);
  auto* pixels = static_cast<unsigned char*>(view.data);
  if (to_file) {
    // Parts covering whole block rows go out by pwrite; the rest by mapping.
    if (write_blocks(band, window, view)) return;
  }
  // One mapping per block row: blocks (by, bx0) .. (by, bx1) are contiguous,
  // and MAP_POPULATE faults exactly them in one go (far cheaper than a fault
  // per page); the mapping is dropped before the next row, so the resident
  // pages of a transfer are the blocks of one block row of the window.
  for (i64 by = by0; by <= by1; ++by) {
    if (to_file) {
      // Only the partial-width blocks at the window's left and right ends
      // are left for the mapping.
      const bool left_partial = window.x > bx0 * bw || (bx0 == bx1 && window.right() < (bx0 + 1) * bw);
      const bool right_partial = window.right() < (bx1 + 1) * bw;
      if (!left_partial && !right_partial) continue;
    }
    const i64 first = (static_cast<i64>(band) * block_rows_ + by) * block_cols_ + bx0;
    const i64 offset = data_offset_ + first * block_bytes_;
    const i64 size = (bx1 - bx0 + 1) * block_bytes_;
    std::unique_ptr<bip::mapped_region> region;
    try {
      region = std::make_unique<bip::mapped_region>(impl_->mapping, to_file ? bip::read_write : bip::read_only,
                                                    offset, static_cast<std::size_t>(size), nullptr,
                                                    to_file ? 0 : MAP_POPULATE);
    } catch (const bip::interprocess_exception& e) {
      fail_input(path_.string(), ": cannot map window ", to_string(window), ": ", e.what());
    }
#ifdef MADV_POPULATE_WRITE
    // MAP_POPULATE maps pages read-only; prefault them writable in one call
    // (Linux >= 5.14) instead of one write fault per page. Best effort.
    if (to_file) ::madvise(region->get_address(), region->get_size(), MADV_POPULATE_WRITE);
#endif
    auto* base = static_cast<unsigned char*>(region->get_address());
    for (i64 bx = bx0; bx <= bx1; ++bx) {
      const Rect block{bx * bw, by * bh, bw, bh};
      const Rect part = block.intersect(window);
      if (part.empty()) continue;
      if (to_file && part.width == bw) continue;  // written by write_blocks()
      unsigned char* block_base = base + (bx - bx0) * block_bytes_;
      const std::size_t row_bytes = static_cast<std::size_t>(part.width) * psize;
      for (i64 y = part.y; y < part.bottom(); ++y) {
        unsigned char* in_block =
            block_base + static_cast<std::size_t>((y - block.y) * bw + (part.x - block.x)) * psize;
        unsigned char* in_view =
            pixels + static_cast<std::size_t>((y - window.y) * view.stride + (part.x - window.x)) * psize;
        if (to_file) std::memcpy(in_block, in_view, row_bytes);
        else std::memcpy(in_view, in_block, row_bytes);
      }
    }
  }
}

}  // namespace tessera

namespace tessera {

bool ChipFile::write_blocks(int band, const Rect& window, const AnyView& view) const {
  // The parts of the window that cover blocks across their full width are
  // contiguous in the file and go out with one pwrite per block: the kernel
  // then knows the pages are overwritten, and neither zero-fills them first
  // nor takes a write fault per page (page faults and system calls are the
  // dominant cost of file-backed streaming). Returns true when nothing is
  // left for the mapping (every part was full width).
  const i64 bw = info_.block_width, bh = info_.block_height;
  const std::size_t psize = pixel_size(info_.type);
  const i64 bx0 = window.x / bw, bx1 = (window.right() - 1) / bw;
  const i64 by0 = window.y / bh, by1 = (window.bottom() - 1) / bh;
  const auto* pixels = static_cast<const unsigned char*>(view.data);
  thread_local std::vector<unsigned char> gather;
  auto put = [&](const void* data, std::size_t n, i64 offset) {
    const auto* p = static_cast<const unsigned char*>(data);
    while (n > 0) {
      const ssize_t w = ::pwrite(impl_->fd, p, n, static_cast<off_t>(offset));
      if (w < 0 && errno == EINTR) continue;
      if (w <= 0) fail_input(file_path_.string(), ": write of window ", to_string(window), " failed: ", std::strerror(errno));
      p += w;
      n -= static_cast<std::size_t>(w);
      offset += w;
    }
  };
  bool all_done = true;
  for (i64 by = by0; by <= by1; ++by)
    for (i64 bx = bx0; bx <= bx1; ++bx) {
      const Rect block{bx * bw, by * bh, bw, bh};
      const Rect part = block.intersect(window);
      if (part.empty()) continue;
      if (part.width != bw) {
        all_done = false;
        continue;
      }
      const i64 block_offset =
          data_offset_ + ((static_cast<i64>(band) * block_rows_ + by) * block_cols_ + bx) * block_bytes_;
      const std::size_t row_bytes = static_cast<std::size_t>(part.width) * psize;
      auto view_row = [&](i64 y) {
        return pixels + static_cast<std::size_t>((y - window.y) * view.stride + (part.x - window.x)) * psize;
      };
      const i64 first_row_offset = block_offset + ((part.y - block.y) * bw + (part.x - block.x)) * static_cast<i64>(psize);
      if (view.stride == part.width) {
        put(view_row(part.y), row_bytes * static_cast<std::size_t>(part.height), first_row_offset);
      } else {
        gather.resize(row_bytes * static_cast<std::size_t>(part.height));
        for (i64 y = part.y; y < part.bottom(); ++y)
          std::memcpy(gather.data() + static_cast<std::size_t>(y - part.y) * row_bytes, view_row(y), row_bytes);
        put(gather.data(), gather.size(), first_row_offset);
      }
    }
  return all_done;
}

}  // namespace tessera
