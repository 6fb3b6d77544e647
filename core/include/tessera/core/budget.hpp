// MemoryBudget: accounting of the bytes a streaming job holds.
//
// The engine reserves each tile's buffers (inputs with halo, outputs,
// mapping windows, the kernel's declared per-tile bytes) when the tile starts
// and releases them when its last write has finished; per-worker scratch is
// reserved once per worker. reserve() never lets the accounted total exceed
// the limit: it throws InternalError if it would (the engine sizes its token
// pool so that it cannot). peak() is the largest total ever held.
// Thread-safe.
#pragma once

#include <atomic>
#include <cstdint>

namespace tessera {

class MemoryBudget {
 public:
  explicit MemoryBudget(std::int64_t limit_bytes);

  void reserve(std::int64_t bytes);
  void release(std::int64_t bytes);

  std::int64_t limit() const { return limit_; }
  std::int64_t in_use() const { return in_use_.load(); }
  std::int64_t peak() const { return peak_.load(); }

 private:
  std::int64_t limit_;
  std::atomic<std::int64_t> in_use_{0};
  std::atomic<std::int64_t> peak_{0};
};

}  // namespace tessera
