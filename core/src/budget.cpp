#include "tessera/core/budget.hpp"

#include "tessera/core/error.hpp"
#include "tessera/core/units.hpp"

namespace tessera {

MemoryBudget::MemoryBudget(std::int64_t limit_bytes) : limit_(limit_bytes) {
  if (limit_bytes <= 0) fail_input("memory budget must be positive, got ", limit_bytes, " bytes");
}

void MemoryBudget::reserve(std::int64_t bytes) {
  TESSERA_ASSERT(bytes >= 0, "negative reservation ", bytes);
  const std::int64_t now = in_use_.fetch_add(bytes) + bytes;
  if (now > limit_) {
    in_use_.fetch_sub(bytes);
    TESSERA_ASSERT(false, "memory budget exceeded: ", format_byte_size(now), " > ", format_byte_size(limit_));
  }
  std::int64_t peak = peak_.load();
  while (now > peak && !peak_.compare_exchange_weak(peak, now)) {
  }
}

void MemoryBudget::release(std::int64_t bytes) {
  const std::int64_t before = in_use_.fetch_sub(bytes);
  TESSERA_ASSERT(before >= bytes, "released ", bytes, " bytes but only ", before, " were reserved");
}

}  // namespace tessera
