// Large buffers and the arena that carves them.
//
//  * PageBuffer: an owned block of bytes for tile arenas and per-worker
//    state. Blocks from 2 MiB up are rounded up to whole 2 MiB pages,
//    2 MiB-aligned, mapped straight from the kernel and offered to
//    transparent huge pages; smaller ones are 64-byte aligned (malloc).
//    Mapped, not malloc'ed, so that a freed block leaves the process at once:
//    malloc keeps freed heap memory resident and raises its own mmap
//    threshold each time a large block is freed, so the tile buffers of one
//    run would stay resident under the next. Huge pages because on the
//    paravirtualized VMs we measure on, a first-touch fault of a 4 KiB page
//    costs 10-40 us, so a 100 MB SGM workspace in 4 KiB pages costs a third
//    of a second to touch. With `populate`, the pages are faulted in at
//    allocation (MADV_POPULATE_WRITE, Linux >= 5.14; best effort): right for
//    buffers that are filled whole every time (tile arenas), wrong for
//    worst-case sized ones that may be touched in part (SGM's workspace).
//    page_buffer_size() is what the block really takes, the figure to count
//    against a memory budget.
//  * Arena: a bump allocator over a block, handing out 64-byte aligned
//    pieces. An Arena over no block only counts, so sizing and carving share
//    one code path: run the same sequence of take() on a counting arena to
//    learn the bytes (used()), then on the real block. Overflowing the block
//    is a bug (InternalError).
//
// Optionally (guards > 0) every piece is surrounded by guard bytes holding a
// known pattern; check_guards() reports the first piece whose guards were
// overwritten, which is how the engine's footprint check catches a kernel
// writing outside its views.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "tessera/core/error.hpp"

namespace tessera {

inline constexpr i64 kCacheLine = 64;
inline constexpr i64 kHugePage = i64{2} << 20;

constexpr i64 align_up(i64 bytes, i64 alignment = kCacheLine) {
  return (bytes + alignment - 1) / alignment * alignment;
}

// The bytes a PageBuffer of `bytes` really holds.
i64 page_buffer_size(i64 bytes);

class PageBuffer {
 public:
  PageBuffer() = default;
  // Throws std::bad_alloc when the memory is not there.
  explicit PageBuffer(i64 bytes, bool populate = false);

  std::byte* data() const { return data_.get(); }
  i64 size() const { return size_; }  // page_buffer_size(bytes)
  explicit operator bool() const { return static_cast<bool>(data_); }

 private:
  struct Free {
    i64 mapped;  // bytes mapped straight from the kernel (munmap), or 0 (std::free)
    void operator()(std::byte* p) const;
  };
  std::unique_ptr<std::byte[], Free> data_;
  i64 size_ = 0;
};

class Arena {
 public:
  // A counting arena (no block).
  Arena() = default;
  // Carves [base, base + size); base need not be aligned. guards: bytes of
  // guard pattern before and after every piece (a multiple of 64, or 0).
  Arena(std::byte* base, i64 size, i64 guards = 0);

  // `count` objects of T, 64-byte aligned (uninitialized; nullptr when counting).
  template <class T>
  T* take(i64 count) {
    return static_cast<T*>(take_bytes(count * static_cast<i64>(sizeof(T))));
  }
  void* take_bytes(i64 bytes);

  // Bytes used so far, plus the slack of aligning an unaligned base: the
  // size of the block that a second run of the same takes needs.
  i64 used() const { return used_ + kCacheLine; }
  // The unused rest of the block (64-byte aligned), for transient use.
  std::byte* rest() const;
  i64 rest_size() const;

  // Empty when every guard holds its pattern, else which piece (by index in
  // take order) lost a guard and on which side.
  std::string check_guards() const;

 private:
  std::byte* base_ = nullptr;  // aligned
  i64 size_ = 0;
  i64 used_ = 0;
  i64 guards_ = 0;
  std::vector<std::pair<i64, i64>> pieces_;  // offset, bytes (with guards only)
};

}  // namespace tessera
