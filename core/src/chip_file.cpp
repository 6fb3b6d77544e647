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
  int fd = -1;  // for pread/pwrite
  ~Impl() {
    if (fd >= 0) ::close(fd);
  }
};

ChipFile::ChipFile(fs::path path, ChipInfo info, bool writable)
    : path_(std::move(path)), info_(std::move(info)), writable_(writable) {
  block_cols_ = (info_.width + info_.block_width - 1) / info_.block_width;
  block_rows_ = (info_.height + info_.block_height - 1) / info_.block_height;
  block_bytes_ = info_.block_width * info_.block_height * static_cast<i64>(pixel_size(info_.type));
}

ChipFile::~ChipFile() {
  impl_.reset();
  pending_.reset();  // an uncommitted chip never survives under any name
}

std::unique_ptr<ChipFile> ChipFile::create_scratch(const fs::path& beside, const std::string& tag,
                                                   const ChipInfo& info) {
  const fs::path dir = beside.has_parent_path() ? beside.parent_path() : fs::path(".");
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) fail_input(dir.string(), ": cannot create the folder (", ec.message(), ")");
  return create(dir / (beside.filename().string() + "." + tag + "-" + std::to_string(::getpid()) + ".chip"), info);
}

std::unique_ptr<ChipFile> ChipFile::create(const fs::path& path, const ChipInfo& requested) {
  validate_info(requested, path);
  // Blocks never larger than the chip: small chips stay small on disk.
  ChipInfo info = requested;
  info.block_width = std::min(info.block_width, info.width);
  info.block_height = std::min(info.block_height, info.height);
  const std::string md = serialize_metadata(info.metadata, path);
  auto chip = std::unique_ptr<ChipFile>(new ChipFile(path, info, true));
  const fs::path& tmp = chip->pending_.emplace(path).temporary();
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

  auto chip = std::unique_ptr<ChipFile>(new ChipFile(path, info, access == Access::ReadWrite));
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
  chip->impl_->fd = ::open(path.c_str(), (access == Access::ReadWrite ? O_RDWR : O_RDONLY) | O_CLOEXEC);
  if (chip->impl_->fd < 0) throw_errno("cannot open chip file", path);
  return chip;
}

void ChipFile::commit() {
  if (!pending_) return;
  // The open descriptor and mapping follow the file to its final name; the
  // mapping's dirty pages are in the page cache that the flush writes out.
  pending_->publish();
  pending_.reset();
}

i64 ChipFile::mapped_bytes(const Rect& window) const {
  // transfer() holds one block part (mapped or staged) at a time.
  return window.intersect(info_.extent()).empty() ? 0 : block_bytes_;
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
  for (i64 by = by0; by <= by1; ++by)
    for (i64 bx = bx0; bx <= bx1; ++bx) {
      const Rect block{bx * bw, by * bh, bw, bh};
      const Rect part = block.intersect(window);
      if (part.empty()) continue;
      BlockPart bp{band, bx, by, block, part};
      if (to_file) {
        // A part spanning the block's width is contiguous in the file: one
        // pwrite. A narrower part shares its rows with pixels of other
        // tiles, so it is written through the mapping (no read-modify-write
        // race).
        if (part.width == bw) syscall_part(bp, window, view, true);
        else mapped_part(bp, window, view, true);
      } else if (read_method_ == ReadMethod::Pread) {
        syscall_part(bp, window, view, false);
      } else {
        mapped_part(bp, window, view, false);
      }
    }
}

i64 ChipFile::part_offset(const BlockPart& bp) const {
  const i64 block_offset =
      data_offset_ + ((static_cast<i64>(bp.band) * block_rows_ + bp.by) * block_cols_ + bp.bx) * block_bytes_;
  return block_offset + (bp.part.y - bp.block.y) * info_.block_width * static_cast<i64>(pixel_size(info_.type));
}

void ChipFile::syscall_part(const BlockPart& bp, const Rect& window, const AnyView& view, bool to_file) const {
  // The rows part.y .. part.bottom() of the block, at full block width, are
  // one contiguous byte range: one pread/pwrite moves them. Rows go straight
  // to or from the view when the layouts agree, else through a per-thread
  // staging buffer (at most one block).
  const std::size_t psize = pixel_size(info_.type);
  const i64 bw = info_.block_width;
  const std::size_t block_row_bytes = static_cast<std::size_t>(bw) * psize;
  const std::size_t bytes = block_row_bytes * static_cast<std::size_t>(bp.part.height);
  const i64 offset = part_offset(bp);
  auto* pixels = static_cast<unsigned char*>(view.data);
  auto view_row = [&](i64 y) {
    return pixels + static_cast<std::size_t>((y - window.y) * view.stride + (bp.part.x - window.x)) * psize;
  };
  const bool direct = bp.part.width == bw && view.stride == bw;
  thread_local std::vector<unsigned char> staging;
  unsigned char* buffer = direct ? view_row(bp.part.y) : nullptr;
  if (!direct) {
    staging.resize(bytes);
    buffer = staging.data();
  }
  const std::size_t part_row_bytes = static_cast<std::size_t>(bp.part.width) * psize;
  const std::size_t skip = static_cast<std::size_t>(bp.part.x - bp.block.x) * psize;
  if (to_file) {
    TESSERA_ASSERT(bp.part.width == bw, "partial block written by pwrite");
    if (!direct)
      for (i64 y = bp.part.y; y < bp.part.bottom(); ++y)
        std::memcpy(buffer + static_cast<std::size_t>(y - bp.part.y) * block_row_bytes, view_row(y), part_row_bytes);
    write_fully(buffer, bytes, offset, window);
  } else {
    read_fully(buffer, bytes, offset, window);
    if (!direct)
      for (i64 y = bp.part.y; y < bp.part.bottom(); ++y)
        std::memcpy(view_row(y), buffer + static_cast<std::size_t>(y - bp.part.y) * block_row_bytes + skip,
                    part_row_bytes);
  }
}

void ChipFile::mapped_part(const BlockPart& bp, const Rect& window, const AnyView& view, bool to_file) const {
  // Maps exactly the rows of the block the part needs, faults them in with
  // one call (MAP_POPULATE for reads; MADV_POPULATE_WRITE, Linux >= 5.14,
  // for writes, best effort) rather than a fault per page, copies, unmaps.
  const std::size_t psize = pixel_size(info_.type);
  const i64 bw = info_.block_width;
  const std::size_t block_row_bytes = static_cast<std::size_t>(bw) * psize;
  const std::size_t bytes = block_row_bytes * static_cast<std::size_t>(bp.part.height);
  std::unique_ptr<bip::mapped_region> region;
  try {
    region = std::make_unique<bip::mapped_region>(impl_->mapping, to_file ? bip::read_write : bip::read_only,
                                                  part_offset(bp), bytes, nullptr, to_file ? 0 : MAP_POPULATE);
  } catch (const bip::interprocess_exception& e) {
    fail_input(path_.string(), ": cannot map window ", to_string(window), ": ", e.what());
  }
#ifdef MADV_POPULATE_WRITE
  if (to_file) ::madvise(region->get_address(), region->get_size(), MADV_POPULATE_WRITE);
#endif
  auto* base = static_cast<unsigned char*>(region->get_address());
  auto* pixels = static_cast<unsigned char*>(view.data);
  const std::size_t row_bytes = static_cast<std::size_t>(bp.part.width) * psize;
  for (i64 y = bp.part.y; y < bp.part.bottom(); ++y) {
    unsigned char* in_block =
        base + static_cast<std::size_t>(y - bp.part.y) * block_row_bytes + static_cast<std::size_t>(bp.part.x - bp.block.x) * psize;
    unsigned char* in_view =
        pixels + static_cast<std::size_t>((y - window.y) * view.stride + (bp.part.x - window.x)) * psize;
    if (to_file) std::memcpy(in_block, in_view, row_bytes);
    else std::memcpy(in_view, in_block, row_bytes);
  }
}

void ChipFile::read_fully(void* data, std::size_t n, i64 offset, const Rect& window) const {
  auto* p = static_cast<unsigned char*>(data);
  while (n > 0) {
    const ssize_t r = ::pread(impl_->fd, p, n, static_cast<off_t>(offset));
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0)
      fail_input(file_path().string(), ": read of window ", to_string(window), " failed: ",
                 r == 0 ? "unexpected end of file" : std::strerror(errno));
    p += r;
    n -= static_cast<std::size_t>(r);
    offset += r;
  }
}

void ChipFile::write_fully(const void* data, std::size_t n, i64 offset, const Rect& window) const {
  const auto* p = static_cast<const unsigned char*>(data);
  while (n > 0) {
    const ssize_t w = ::pwrite(impl_->fd, p, n, static_cast<off_t>(offset));
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0)
      fail_input(file_path().string(), ": write of window ", to_string(window), " failed: ", std::strerror(errno));
    p += w;
    n -= static_cast<std::size_t>(w);
    offset += w;
  }
}

}  // namespace tessera

