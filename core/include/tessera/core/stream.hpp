// stream(): runs a tile kernel over a tile grid with bounded memory.
//
// The job is a tbb::flow::graph:
//
//   tile ids --> limiter_node (tokens) --> tile node (parallel):
//       reserve the tile's bytes, read inputs (halo + edge policy),
//       run the kernel, write the plain outputs
//   --> sequencer_node (tile-id order) --> accumulate node (serial):
//       add accumulating outputs into their sinks
//   --> release the tile's bytes, progress, limiter decrement
//
// so a tile's token returns only at the true end of its life, after its last
// write. The number of tokens follows from the budget:
//     tokens = min(max_tiles_in_flight, (budget - threads * scratch) / tile_bytes)
// where tile_bytes is the largest per-tile need over the grid (input buffers
// with halo, output buffers, the mapped file windows of reads and writes, and
// the kernel's extra_tile_bytes). A budget that cannot hold one tile plus the
// workers' scratch is an InputError before any pixel moves, saying how much
// is needed. The accounted peak (StreamSummary::accounted_peak) never exceeds
// the budget.
//
// Results do not depend on the thread count or the number of tokens: each
// tile is computed from its own inputs, and accumulation is done in tile-id
// order.
//
// Errors: the first exception thrown by a read, a kernel or a write cancels
// the graph; stream() rethrows it once, as KernelError naming the kernel, the
// tile id and rect (or the original InputError/Error type's message for I/O).
// Outputs are never committed by stream(): the caller commits its ChipFiles
// after stream() returns, so a failed job publishes nothing.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "tessera/core/error.hpp"
#include "tessera/core/kernel.hpp"
#include "tessera/core/raster_source.hpp"
#include "tessera/core/tile_grid.hpp"

namespace tessera {

struct StreamOptions {
  i64 tile_width = 500;
  i64 tile_height = 500;
  int threads = 0;                       // 0: all cores
  std::int64_t memory_budget = 512LL << 20;
  int max_tiles_in_flight = 0;           // 0: 2 * threads + 2 (more does not help)
  // Extent of the tile grid; empty: the first output's extent (or, with no
  // outputs, the first input's).
  Rect extent{};
  // Called after each tile with (tiles done, tiles total), from one thread at a time.
  std::function<void(i64, i64)> progress;

  // Empty when valid, else what is wrong.
  std::string validate() const;
};

struct StreamSummary {
  std::string kernel;
  i64 tiles = 0;
  int threads = 0;
  int tokens = 0;                      // tiles allowed in flight
  std::int64_t tile_bytes = 0;         // accounted per tile in flight
  std::int64_t scratch_bytes = 0;      // per worker
  std::int64_t budget = 0;
  std::int64_t accounted_peak = 0;     // never above budget
  double seconds = 0;

  std::string brief() const;           // one line
};

// A kernel failure with its context.
class KernelError : public Error {
 public:
  KernelError(std::string kernel, i64 tile_id, Rect rect, const std::string& what);
  const std::string& kernel() const { return kernel_; }
  i64 tile_id() const { return tile_id_; }
  const Rect& rect() const { return rect_; }

 private:
  std::string kernel_;
  i64 tile_id_;
  Rect rect_;
};

StreamSummary stream(const TileKernel& kernel, const std::vector<const RasterSource*>& inputs,
                     const std::vector<RasterSink*>& outputs, const StreamOptions& options);

}  // namespace tessera
