// stream(): runs a tile kernel over a tile grid with bounded memory.
//
// A job runs in three steps, all inside options.memory_budget:
//
//  1. fit: the engine cuts its grid (options' tile size, the kernel's halo)
//     and, when the kernel has a plan step, plans every tile (a parallel pass
//     that reads only the in_plan ports, each worker holding one tile's
//     plan reads). From the plans it knows each tile's bytes (input buffers
//     with their windows, outputs, the file windows a read or write holds, the
//     kernel's tile_bytes) and the per-worker state. If the largest tile and
//     the workers' state do not fit the budget it uses fewer workers, then
//     (if KernelSpec::min_tile allows) tiles of half the side, planned anew,
//     and says what it chose (StreamSummary::fit). A budget that cannot hold
//     one minimal tile and one worker is an InputError before any pixel of the
//     main pass moves, saying how much is needed.
//  2. stream: a tbb::flow::graph
//
//       tile ids --> limiter_node (tokens) --> tile node (parallel):
//           read inputs (window + edge policy), run the kernel, write the
//           plain outputs
//       --> sequencer_node (tile-id order; when the kernel accumulates or
//           has a summary) --> finish node (serial): add accumulating
//           outputs into their sinks, fold the tile's summary, progress
//       --> limiter decrement
//
//     so a tile's token returns only at the true end of its life, after its
//     last write. tokens = min(max_tiles_in_flight, (budget - workers *
//     state) / tile_bytes, tiles); StreamSummary::accounted_peak never
//     exceeds the budget.
//  3. summary: the per-tile summaries combined in tile-id order.
//
// Results do not depend on the number of workers or tokens: each tile is
// computed from its own inputs, accumulation and summaries are in tile-id
// order. They do depend on the tile size for kernels whose tiles are not
// independent of their size (SGM's path truncation), which is why shrinking
// tiles is the kernel's choice (min_tile).
//
// Errors: the first exception thrown by a plan step, a read, a kernel or a
// write cancels the graph and reaches the caller once. A tessera::Error keeps
// its type (catch InputError as InputError) with the site attached
// (Error::site(): kernel, tile id, core); any other exception becomes a
// KernelError (an InternalError) with the site and the original text.
// Outputs are never committed by stream(): the caller commits its ChipFiles
// after stream() returns, so a failed job publishes nothing.
//
// Library calls here have no process-global effects: the workers run in a
// task_arena of their own; the default worker count is
// tbb::info::default_concurrency() (it follows the process's affinity mask).
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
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
  int threads = 0;                       // 0: tbb::info::default_concurrency()
  std::int64_t memory_budget = 512LL << 20;
  int max_tiles_in_flight = 0;           // 0: 2 * workers + 2 (more does not help)
  // Extent of the tile grid; empty: the first output's extent (or, with no
  // outputs, the first input's).
  Rect extent{};
  // Called after each tile with (tiles done, tiles total), from one thread at a time.
  std::function<void(i64, i64)> progress;
  // Guard bytes around the tile buffers, checked after every tile (catches a
  // kernel writing outside its views). On in debug builds.
#ifdef NDEBUG
  bool check_footprint = false;
#else
  bool check_footprint = true;
#endif

  // Throws InputError naming the option and what is allowed.
  void validate() const;
  // The worker count `threads` resolves to.
  int resolved_threads() const;
};

struct StreamSummary {
  std::string kernel;
  i64 tiles = 0;
  i64 tile_width = 0, tile_height = 0;  // of the grid that ran (after fitting)
  int threads = 0;                      // workers that ran (after fitting)
  int tokens = 0;                       // tiles allowed in flight
  std::int64_t tile_bytes = 0;          // accounted per tile in flight
  std::int64_t worker_bytes = 0;        // per worker's state
  std::int64_t plan_bytes = 0;          // per planning worker's reads
  std::int64_t budget = 0;
  std::int64_t accounted_peak = 0;      // never above budget
  std::string fit;                      // what fitting the budget changed; empty when nothing
  double plan_seconds = 0;
  double seconds = 0;                   // fitting, planning and streaming

  std::string brief() const;            // one line
};

// The result of a kernel with a summary.
template <class Summary>
struct StreamResult {
  StreamSummary stream;
  Summary summary;
};

// A foreign exception (not a tessera::Error) that escaped a kernel, with its
// site attached (what(), site()).
class KernelError : public InternalError {
 public:
  KernelError(const TileSite& site, const std::string& what);
  const std::string& kernel() const { return site()->kernel; }
  i64 tile_id() const { return site()->tile_id; }
  const Rect& rect() const { return site()->rect; }
};

namespace detail {

// The engine's view of a kernel, with its types erased (stream() below
// adapts a Kernel<...> to it).
class ErasedKernel {
 public:
  virtual ~ErasedKernel() = default;
  virtual const KernelSpec& spec() const = 0;
  virtual bool has_plan() const = 0;
  virtual bool has_summary() const = 0;
  // Before planning a grid of `tiles` tiles (drops earlier plans).
  virtual void begin(i64 tiles) = 0;
  // Before streaming with `n` tiles in flight.
  virtual void slots(int n) = 0;
  // Plans tile ctx.tile.id and keeps the plan (concurrent for different tiles).
  virtual const TilePlan& plan(const PlanContext& ctx) = 0;
  virtual std::shared_ptr<void> make_state(const WorkerContext& w) = 0;
  // Runs a tile; its summary stays in `slot` until fold(slot).
  virtual void run(const Tile& tile, int worker, void* state, const TileInputs& in, const TileOutputs& out,
                   int slot) = 0;
  // Adds the summary in `slot` to the total (serial, in tile-id order).
  virtual void fold(int slot) = 0;
};

StreamSummary run_stream(ErasedKernel& kernel, const std::vector<const RasterSource*>& inputs,
                         const std::vector<RasterSink*>& outputs, const StreamOptions& options);

template <class Summary, class State, class Plan>
class KernelAdapter final : public ErasedKernel {
 public:
  explicit KernelAdapter(const Kernel<Summary, State, Plan>& k) : k_(k) {
    TESSERA_ASSERT(static_cast<bool>(k.run), "kernel '", k.spec.name, "' has no run function");
  }
  const KernelSpec& spec() const override { return k_.spec; }
  bool has_plan() const override { return static_cast<bool>(k_.plan); }
  bool has_summary() const override { return !std::is_same_v<Summary, NoSummary>; }
  void begin(i64 tiles) override {
    plans_.clear();
    if (k_.plan) plans_.resize(static_cast<std::size_t>(tiles));
  }
  void slots(int n) override {
    slot_summaries_.assign(static_cast<std::size_t>(n), Summary{});
    total_ = Summary{};
  }
  const TilePlan& plan(const PlanContext& ctx) override {
    Plan& p = plans_.at(static_cast<std::size_t>(ctx.tile.id));
    p = k_.plan(ctx);
    return p;
  }
  std::shared_ptr<void> make_state(const WorkerContext& w) override {
    if (k_.make_state) return std::make_shared<State>(k_.make_state(w));
    if constexpr (std::is_default_constructible_v<State>) return std::make_shared<State>();
    else TESSERA_ASSERT(false, "kernel '", k_.spec.name, "': its State needs make_state");
    return nullptr;
  }
  void run(const Tile& tile, int worker, void* state, const TileInputs& in, const TileOutputs& out,
           int slot) override {
    const Plan& plan = k_.plan ? plans_[static_cast<std::size_t>(tile.id)] : default_plan_;
    const TileContext<State, Plan> ctx{tile, worker, plan, *static_cast<State*>(state)};
    if constexpr (std::is_same_v<Summary, NoSummary>) k_.run(ctx, in, out);
    else slot_summaries_[static_cast<std::size_t>(slot)] = k_.run(ctx, in, out);
  }
  void fold(int slot) override {
    if constexpr (!std::is_same_v<Summary, NoSummary>) total_ += slot_summaries_[static_cast<std::size_t>(slot)];
  }
  Summary& total() { return total_; }

 private:
  const Kernel<Summary, State, Plan>& k_;
  std::vector<Plan> plans_;
  Plan default_plan_{};
  std::vector<Summary> slot_summaries_;
  Summary total_{};
};

}  // namespace detail

// Streams `kernel` from `inputs` (one per input port) into `outputs` (one per
// output port). Returns the StreamSummary, or for a kernel with a Summary a
// StreamResult holding both.
template <class Summary, class State, class Plan>
auto stream(const Kernel<Summary, State, Plan>& kernel, const std::vector<const RasterSource*>& inputs,
            const std::vector<RasterSink*>& outputs, const StreamOptions& options) {
  detail::KernelAdapter<Summary, State, Plan> adapter(kernel);
  StreamSummary s = detail::run_stream(adapter, inputs, outputs, options);
  if constexpr (std::is_same_v<Summary, NoSummary>) return s;
  else return StreamResult<Summary>{std::move(s), std::move(adapter.total())};
}

}  // namespace tessera
