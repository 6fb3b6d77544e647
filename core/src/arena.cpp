#include "tessera/core/arena.hpp"

#include <sys/mman.h>

#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <new>
#include <sstream>

namespace tessera {

namespace {
constexpr std::byte kGuardByte{0xA5};
}

i64 page_buffer_size(i64 bytes) {
  return bytes >= kHugePage ? align_up(bytes, kHugePage) : align_up(std::max<i64>(bytes, 1));
}

void PageBuffer::Free::operator()(std::byte* p) const {
  if (mapped > 0)
    ::munmap(p, static_cast<std::size_t>(mapped));
  else
    std::free(p);
}

PageBuffer::PageBuffer(i64 bytes, bool populate) : size_(page_buffer_size(bytes)) {
  const bool huge = size_ >= kHugePage;
  if (!huge) {
    auto* p = static_cast<std::byte*>(std::aligned_alloc(static_cast<std::size_t>(kCacheLine), static_cast<std::size_t>(size_)));
    if (!p) throw std::bad_alloc();
    data_ = std::unique_ptr<std::byte[], Free>(p, Free{0});
    return;
  }
  // 2 MiB-aligned: map one huge page more, then unmap the ends.
  const auto size = static_cast<std::size_t>(size_), span = size + static_cast<std::size_t>(kHugePage);
  void* m = ::mmap(nullptr, span, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  if (m == MAP_FAILED) throw std::bad_alloc();
  const auto start = reinterpret_cast<std::uintptr_t>(m);
  const std::uintptr_t aligned = (start + static_cast<std::uintptr_t>(kHugePage) - 1) & ~static_cast<std::uintptr_t>(kHugePage - 1);
  const std::size_t head = aligned - start, tail = span - head - size;
  if (head > 0) ::munmap(m, head);
  if (tail > 0) ::munmap(reinterpret_cast<void*>(aligned + size), tail);
  auto* p = reinterpret_cast<std::byte*>(aligned);
#ifdef MADV_HUGEPAGE
  ::madvise(p, size, MADV_HUGEPAGE);
#endif
#ifdef MADV_POPULATE_WRITE
  if (populate) ::madvise(p, size, MADV_POPULATE_WRITE);
#endif
  data_ = std::unique_ptr<std::byte[], Free>(p, Free{size_});
}

Arena::Arena(std::byte* base, i64 size, i64 guards) : guards_(guards) {
  TESSERA_ASSERT(guards >= 0 && guards % kCacheLine == 0, "arena guards ", guards, " must be a multiple of 64");
  TESSERA_ASSERT(base != nullptr || size == 0, "arena over a null block of ", size, " bytes");
  const auto misalign = static_cast<i64>(reinterpret_cast<std::uintptr_t>(base) % kCacheLine);
  const i64 skip = misalign ? kCacheLine - misalign : 0;
  base_ = base ? base + skip : nullptr;
  size_ = std::max<i64>(0, size - skip);
}

void* Arena::take_bytes(i64 bytes) {
  TESSERA_ASSERT(bytes >= 0, "negative arena request ", bytes);
  const i64 piece = align_up(bytes);
  const i64 offset = used_ + guards_;
  used_ = offset + piece + guards_;
  if (!base_) return nullptr;
  TESSERA_ASSERT(used_ <= size_, "arena overflow: ", used_, " > ", size_, " bytes");
  if (guards_ > 0) {
    std::memset(base_ + offset - guards_, static_cast<int>(kGuardByte), static_cast<std::size_t>(guards_));
    std::memset(base_ + offset + piece, static_cast<int>(kGuardByte), static_cast<std::size_t>(guards_));
    pieces_.emplace_back(offset, piece);
  }
  return base_ + offset;
}

std::byte* Arena::rest() const { return base_ ? base_ + used_ : nullptr; }

i64 Arena::rest_size() const { return size_ - used_; }

std::string Arena::check_guards() const {
  auto intact = [&](i64 from) {
    for (i64 i = 0; i < guards_; ++i)
      if (base_[from + i] != kGuardByte) return false;
    return true;
  };
  for (std::size_t k = 0; k < pieces_.size(); ++k) {
    const auto [offset, bytes] = pieces_[k];
    std::ostringstream out;
    if (!intact(offset - guards_)) out << "piece " << k << ": bytes before it were overwritten";
    else if (!intact(offset + bytes)) out << "piece " << k << ": bytes after it were overwritten";
    if (!out.str().empty()) return out.str();
  }
  return {};
}

}  // namespace tessera
