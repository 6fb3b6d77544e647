// ChipFile: a raster stored in one memory-mapped file, read and written by
// tile windows (Boost.Interprocess file mappings).
//
// File layout (all integers little-endian):
//   bytes 0..127   header: magic "TESSCHIP", format version (1), pixel type,
//                  bands, width, height, block width, block height, nodata
//                  flag + value, metadata length, data offset, file size, and
//                  a checksum of the header fields;
//   then           metadata: UTF-8 "key=value\n" lines (georeferencing, RPC
//                  coefficients, ... as the raster module hands them over);
//   data offset    (4096-aligned) pixel blocks, band-major: band b, block row
//                  by, block column bx at
//                  data_offset + ((b * block_rows + by) * block_cols + bx) * block_bytes,
//                  each block block_width x block_height pixels, row-major;
//                  edge blocks are stored full-size (padding never read).
// The rows of one block that a tile window meets are one contiguous byte
// range, so a window moves with one system call or one mapping per block it
// meets, and mappings are dropped after each copy: resident pages follow the
// tiles in flight rather than the chip size.
//
// open() validates the header (magic, version, type, sizes, checksum) and the
// file size; a truncated or corrupt file throws InputError naming the file and
// the field. create() writes to "<path>.partial-<pid>" and commit() publishes it
// under <path> (an AtomicFile, atomic_file.hpp: flush, rename, flush of the
// folder); a ChipFile destroyed without commit() removes its temporary file,
// so a failed run never leaves a half-written chip under the final name.
//
// Thread safety: read() and write() may be called concurrently from several
// threads on one ChipFile; concurrent writes must touch disjoint pixels.
#pragma once

#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "tessera/core/atomic_file.hpp"
#include "tessera/core/raster_source.hpp"

namespace tessera {

using Metadata = std::vector<std::pair<std::string, std::string>>;

// Value of key in md, or nullopt.
std::optional<std::string> find_metadata(const Metadata& md, const std::string& key);

struct ChipInfo {
  i64 width = 0;
  i64 height = 0;
  int bands = 1;
  PixelType type = PixelType::F32;
  // Block size: chosen to match the tiles that will write the chip (a tile
  // size that is a multiple of the block width writes every block with one
  // system call); clamped to the chip size on creation.
  i64 block_width = 500;
  i64 block_height = 500;
  std::optional<double> nodata;
  Metadata metadata;

  RasterInfo raster_info() const { return RasterInfo{width, height, bands, type, nodata}; }
  Rect extent() const { return Rect{0, 0, width, height}; }
};

class ChipFile final : public RasterSource, public RasterSink {
 public:
  enum class Access { ReadOnly, ReadWrite };
  // How windows are read. Pread: one pread per block part (the rows of a
  // block a window meets are one contiguous range). Mapped: map the part,
  // fault it in with MAP_POPULATE, copy, unmap. Both give the same pixels;
  // on the paravirtualized machines this project runs on, page-table
  // population and TLB shootdowns make Mapped about 5x slower per window
  // (benchmarks/engine_bench.cpp, BM_ChipWindow), so Pread is the default.
  // Writes of parts spanning a block's width use pwrite; narrower parts
  // share their rows with other tiles' pixels and go through the mapping.
  enum class ReadMethod { Pread, Mapped };
  void set_read_method(ReadMethod m) { read_method_ = m; }

  // Opens an existing chip. Throws InputError if missing, truncated or corrupt.
  static std::unique_ptr<ChipFile> open(const std::filesystem::path& path, Access access = Access::ReadOnly);
  // Creates a new chip (pixels zero) under a temporary name; call commit().
  // Throws InputError on invalid info (sizes, bands, block sizes) or I/O failure.
  static std::unique_ptr<ChipFile> create(const std::filesystem::path& path, const ChipInfo& info);
  // A scratch chip for an intermediate of the output `beside`: created as
  // "<beside>.<tag>-<pid>.chip" in beside's folder (made if missing) and
  // never meant to be committed, so it vanishes when it closes, whatever
  // happens. Throws as create().
  static std::unique_ptr<ChipFile> create_scratch(const std::filesystem::path& beside, const std::string& tag,
                                                  const ChipInfo& info);

  ~ChipFile() override;
  ChipFile(const ChipFile&) = delete;
  ChipFile& operator=(const ChipFile&) = delete;

  const ChipInfo& chip_info() const { return info_; }
  const std::filesystem::path& path() const { return path_; }
  bool committed() const { return !pending_; }

  // Publishes the temporary file as path() (AtomicFile::publish). Idempotent.
  void commit();

  // RasterSource / RasterSink.
  RasterInfo info() const override { return info_.raster_info(); }
  void read(int band, const Rect& window, const AnyView& dst) const override;
  void write(int band, const AnyView& src) override;
  bool readable() const override { return true; }
  std::string describe() const override { return path_.string(); }
  i64 access_bytes(const Rect& window) const override { return mapped_bytes(window); }

  // Typed conveniences: the window is the view's rect.
  template <class T>
  void read(int band, View<T> dst) const { read(band, dst.rect(), AnyView::of(dst)); }
  template <class T>
  void write(int band, View<const T> src) { write(band, AnyView::of(src)); }
  template <class T>
  Image<T> read_image(int band, const Rect& window) const {
    Image<T> img(window);
    read(band, img.view());
    return img;
  }

  // Bytes a read or write of this window holds at once beyond the caller's
  // buffer (one block: the mapping or the staging buffer of a part); the
  // engine counts this against the memory budget.
  i64 mapped_bytes(const Rect& window) const;

 private:
  struct Impl;
  ChipFile(std::filesystem::path path, ChipInfo info, bool writable);
  // Where the bytes are now: the temporary file until commit(), then path().
  const std::filesystem::path& file_path() const { return pending_ ? pending_->temporary() : path_; }
  struct BlockPart {
    int band;
    i64 bx, by;
    Rect block, part;
  };
  void transfer(int band, const Rect& window, const AnyView& view, bool to_file) const;
  i64 part_offset(const BlockPart& bp) const;
  void syscall_part(const BlockPart& bp, const Rect& window, const AnyView& view, bool to_file) const;
  void mapped_part(const BlockPart& bp, const Rect& window, const AnyView& view, bool to_file) const;
  void read_fully(void* data, std::size_t n, i64 offset, const Rect& window) const;
  void write_fully(const void* data, std::size_t n, i64 offset, const Rect& window) const;
  ReadMethod read_method_ = ReadMethod::Pread;

  std::filesystem::path path_;  // final name
  ChipInfo info_;
  bool writable_;
  std::optional<AtomicFile> pending_;  // set from create() until commit()
  i64 data_offset_ = 0;
  i64 block_cols_ = 0, block_rows_ = 0, block_bytes_ = 0;
  std::unique_ptr<Impl> impl_;
};

}  // namespace tessera
