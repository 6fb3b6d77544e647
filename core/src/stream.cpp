#include "tessera/core/stream.hpp"

#include <oneapi/tbb/concurrent_queue.h>
#include <oneapi/tbb/enumerable_thread_specific.h>
#include <oneapi/tbb/flow_graph.h>
#include <oneapi/tbb/task_arena.h>

#include <sys/mman.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <new>
#include <limits>
#include <mutex>
#include <sstream>
#include <thread>

#include "tessera/core/budget.hpp"
#include "tessera/core/units.hpp"

namespace tessera {

namespace flow = tbb::flow;

std::string StreamOptions::validate() const {
  std::ostringstream out;
  if (tile_width <= 0 || tile_height <= 0) out << "tile size must be positive, got " << tile_width << " x " << tile_height;
  else if (threads < 0) out << "threads must be >= 0 (0 = all cores), got " << threads;
  else if (memory_budget <= 0) out << "memory budget must be positive, got " << memory_budget << " bytes";
  else if (max_tiles_in_flight < 0) out << "max_tiles_in_flight must be >= 0, got " << max_tiles_in_flight;
  return out.str();
}

std::string StreamSummary::brief() const {
  std::ostringstream out;
  out << kernel << ": " << tiles << " tiles in " << seconds << " s, " << threads << " threads, " << tokens
      << " tiles in flight x " << format_byte_size(tile_bytes) << ", accounted peak "
      << format_byte_size(accounted_peak) << " of " << format_byte_size(budget);
  return out.str();
}

KernelError::KernelError(std::string kernel, i64 tile_id, Rect rect, const std::string& what)
    : Error("kernel '" + kernel + "' failed on tile " + std::to_string(tile_id) + " " + to_string(rect) + ": " + what),
      kernel_(std::move(kernel)), tile_id_(tile_id), rect_(rect) {}

namespace {

constexpr i64 kAlign = 64;
i64 align_up(i64 v) { return (v + kAlign - 1) / kAlign * kAlign; }

// The rectangle of nearest raster pixels of window w: w clamped onto the
// extent (never empty for a non-empty extent).
Rect clamp_onto(const Rect& w, const Rect& extent) {
  auto clampv = [](i64 v, i64 lo, i64 hi) { return std::min(std::max(v, lo), hi); };
  const i64 x0 = clampv(w.x, extent.x, extent.right() - 1), x1 = clampv(w.right() - 1, extent.x, extent.right() - 1);
  const i64 y0 = clampv(w.y, extent.y, extent.bottom() - 1), y1 = clampv(w.bottom() - 1, extent.y, extent.bottom() - 1);
  return Rect{x0, y0, x1 - x0 + 1, y1 - y0 + 1};
}

// Per input port and tile: where to read and what fills the rest.
struct InputPlan {
  Rect window;     // what the kernel sees
  Rect available;  // the raster pixels read (window clipped, or the nearest pixels for Replicate)
  bool staged;     // read into a staging area first (type conversion or available not inside window)
};

InputPlan plan_input(const InputPort& port, const RasterInfo& info, const Rect& window) {
  InputPlan p;
  p.window = window;
  const Rect extent = info.extent();
  const Rect inside = window.intersect(extent);
  if (port.edge == EdgePolicy::Replicate) p.available = clamp_onto(window, extent);
  else p.available = inside;
  p.staged = info.type != port.type || !window.contains(p.available);
  return p;
}

i64 bytes_of(const Rect& r, PixelType t) { return r.area() * static_cast<i64>(pixel_size(t)); }

struct Layout {
  std::vector<std::vector<InputPlan>> inputs;  // [tile][port]
  i64 max_tile_bytes = 0;
};

i64 tile_bytes_for(const KernelSpec& spec, const std::vector<const RasterSource*>& inputs,
                   const std::vector<RasterSink*>& outputs, const Tile& tile, const std::vector<InputPlan>& plans) {
  i64 bytes = spec.extra_tile_bytes;
  i64 staging = 0, access = 0;
  for (std::size_t p = 0; p < plans.size(); ++p) {
    const auto& port = spec.inputs[p];
    bytes += port.bands * align_up(bytes_of(plans[p].window, port.type));
    if (plans[p].staged) {
      i64 stage = align_up(bytes_of(plans[p].available, inputs[p]->info().type));
      // A window off the raster converts the nearest pixels in a second area.
      if (!plans[p].window.contains(plans[p].available)) stage += bytes_of(plans[p].available, port.type);
      staging = std::max(staging, stage);
    }
    access = std::max(access, inputs[p]->access_bytes(plans[p].available));
  }
  for (std::size_t o = 0; o < outputs.size(); ++o) {
    const auto& port = spec.outputs[o];
    const Rect r = port.accumulate ? tile.read : tile.core;
    bytes += port.bands * align_up(bytes_of(r, port.type));
    const PixelType sink_type = outputs[o]->info().type;
    if (port.accumulate || sink_type != port.type) staging = std::max(staging, bytes_of(r, sink_type));
    access = std::max(access, outputs[o]->access_bytes(r));
  }
  // One staging area and one file access at a time per tile.
  return bytes + align_up(staging) + access;
}

void check_ports(const KernelSpec& spec, const std::vector<const RasterSource*>& inputs,
                 const std::vector<RasterSink*>& outputs, const Rect& extent) {
  const std::string& k = spec.name;
  if (inputs.size() != spec.inputs.size())
    fail_input("kernel '", k, "' has ", spec.inputs.size(), " input ports, got ", inputs.size(), " rasters");
  if (outputs.size() != spec.outputs.size())
    fail_input("kernel '", k, "' has ", spec.outputs.size(), " output ports, got ", outputs.size(), " rasters");
  for (std::size_t p = 0; p < inputs.size(); ++p) {
    TESSERA_ASSERT(inputs[p] != nullptr, "null input ", p);
    const RasterInfo info = inputs[p]->info();
    const auto& port = spec.inputs[p];
    if (port.bands < 1 || info.bands < port.bands)
      fail_input("kernel '", k, "' input '", port.name, "' needs ", port.bands, " band(s), ", inputs[p]->describe(),
                 " has ", info.bands);
    if (info.width <= 0 || info.height <= 0)
      fail_input("kernel '", k, "' input '", port.name, "': ", inputs[p]->describe(), " is empty");
  }
  for (std::size_t o = 0; o < outputs.size(); ++o) {
    TESSERA_ASSERT(outputs[o] != nullptr, "null output ", o);
    const RasterInfo info = outputs[o]->info();
    const auto& port = spec.outputs[o];
    if (port.bands < 1 || info.bands < port.bands)
      fail_input("kernel '", k, "' output '", port.name, "' writes ", port.bands, " band(s), ",
                 outputs[o]->describe(), " has ", info.bands);
    if (info.extent() != extent)
      fail_input("kernel '", k, "' output '", port.name, "': ", outputs[o]->describe(), " is ", info.width, " x ",
                 info.height, ", the job's extent is ", extent.width, " x ", extent.height);
    if (port.accumulate) {
      if (!outputs[o]->readable())
        fail_input("kernel '", k, "' accumulates into '", port.name, "' but ", outputs[o]->describe(),
                   " cannot be read back");
      if (!is_floating(info.type) || info.type != port.type)
        fail_input("kernel '", k, "' accumulates into '", port.name, "': the sink must be f32 or f64 of the port's "
                   "type, ", outputs[o]->describe(), " holds ", pixel_type_name(info.type));
    }
  }
}

template <class T>
void replicate_edges(View<T> v, const Rect& avail) {
  // Rows of the available part: extend left and right with the edge pixels.
  const i64 ya = std::max(v.y0(), avail.y), yb = std::min(v.rect().bottom(), avail.bottom());
  for (i64 y = ya; y < yb; ++y) {
    T* row = v.row(y);
    const i64 xa = avail.x - v.x0(), xb = avail.right() - v.x0();
    if (xa > 0) std::fill(row, row + xa, row[xa]);
    if (xb < v.width()) std::fill(row + xb, row + v.width(), row[xb - 1]);
  }
  for (i64 y = v.y0(); y < ya; ++y) std::copy(v.row(ya), v.row(ya) + v.width(), v.row(y));
  for (i64 y = yb; y < v.rect().bottom(); ++y) std::copy(v.row(yb - 1), v.row(yb - 1) + v.width(), v.row(y));
}

// Fills window pixels from `avail` (read at `src`, any place) for Replicate
// when avail is not inside the window (the window lies outside the raster).
template <class T>
void replicate_from(View<T> v, View<const T> src) {
  const Rect a = src.rect();
  for (i64 y = v.y0(); y < v.rect().bottom(); ++y) {
    const i64 sy = std::min(std::max(y, a.y), a.bottom() - 1);
    T* row = v.row(y);
    for (i64 x = v.x0(); x < v.rect().right(); ++x) {
      const i64 sx = std::min(std::max(x, a.x), a.right() - 1);
      row[x - v.x0()] = src(sx, sy);
    }
  }
}

void fill_constant(const AnyView& v, double value) {
  visit_pixel_type(v.type, [&](auto t) {
    using T = decltype(t);
    T fill;
    if constexpr (std::is_floating_point_v<T>) fill = static_cast<T>(value);
    else fill = std::isnan(value) ? T{0} : static_cast<T>(value);
    v.as<T>().fill(fill);
  });
}

// Large buffers (tile arenas, per-worker scratch): from 2 MiB up, rounded up
// to whole 2 MiB pages, 2 MiB-aligned and offered to transparent huge pages.
// Why: on the paravirtualized VMs we measure on, a first-touch fault of a
// 4 KiB page costs 10-40 us. Tile arenas, which every tile fills, are also
// faulted in at once with MADV_POPULATE_WRITE: six fresh 2 MiB arenas took
// about 25 ms of a 45 ms 5000^2 job in 4 KiB faults, and about 1 ms this way.
// Per-worker scratch is not populated: a kernel declares its worst case (SGM
// its widest tile) and may touch less, and populating SGM's ~100 MiB per
// worker halved `bench sgm` at 2 threads. The rounding is counted against
// the budget (buffer_size). Freed with std::free.
struct FreeDeleter {
  void operator()(std::byte* p) const { std::free(p); }
};
using Buffer = std::unique_ptr<std::byte[], FreeDeleter>;

constexpr i64 kHugePage = 2 * 1024 * 1024;

i64 buffer_size(i64 bytes) {
  return bytes >= kHugePage ? (bytes + kHugePage - 1) / kHugePage * kHugePage : align_up(bytes);
}

Buffer allocate_buffer(i64 bytes, bool populate) {
  const i64 size = buffer_size(bytes);
  const bool huge = size >= kHugePage;
  const std::size_t alignment = huge ? static_cast<std::size_t>(kHugePage) : static_cast<std::size_t>(kAlign);
  auto* p = static_cast<std::byte*>(std::aligned_alloc(alignment, static_cast<std::size_t>(size)));
  if (!p) throw std::bad_alloc();
#ifdef MADV_HUGEPAGE
  if (huge) ::madvise(p, static_cast<std::size_t>(size), MADV_HUGEPAGE);
#endif
#ifdef MADV_POPULATE_WRITE
  // Best effort (Linux >= 5.14): without it the pages fault in on first use.
  if (huge && populate) ::madvise(p, static_cast<std::size_t>(size), MADV_POPULATE_WRITE);
#endif
  return Buffer(p);
}

// A tile's memory: one arena per slot, allocated on first use, reused after.
struct Slot {
  Buffer arena;
  i64 size = 0;
};

struct TileDone {
  i64 id = 0;
  int slot = -1;
};

class Arena {
 public:
  Arena(std::byte* base, i64 size) : base_(base), size_(size) {}
  AnyView take(PixelType t, const Rect& r) {
    const i64 bytes = align_up(bytes_of(r, t));
    TESSERA_ASSERT(used_ + bytes <= size_, "tile arena overflow: ", used_ + bytes, " > ", size_);
    AnyView v{base_ + used_, t, r, r.width};
    used_ += bytes;
    return v;
  }
  std::byte* rest() const { return base_ + used_; }

 private:
  std::byte* base_;
  i64 size_;
  i64 used_ = 0;
};

}  // namespace

StreamSummary stream(const TileKernel& kernel, const std::vector<const RasterSource*>& inputs,
                     const std::vector<RasterSink*>& outputs, const StreamOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  const KernelSpec& spec = kernel.spec();
  if (const std::string err = options.validate(); !err.empty()) fail_input("stream '", spec.name, "': ", err);
  if (spec.halo < 0) fail_input("kernel '", spec.name, "': halo must be >= 0, got ", spec.halo);
  if (spec.scratch_bytes < 0 || spec.extra_tile_bytes < 0)
    fail_input("kernel '", spec.name, "': scratch and per-tile bytes must be >= 0");

  Rect extent = options.extent;
  if (extent.empty()) {
    if (!outputs.empty()) extent = outputs.front()->info().extent();
    else if (!inputs.empty()) extent = inputs.front()->info().extent();
    else fail_input("stream '", spec.name, "': no rasters and no extent given");
  }
  check_ports(spec, inputs, outputs, extent);
  // The grid's overlap is the kernel's halo: tile.read is the footprint of
  // accumulating outputs.
  const TileGrid grid(extent, options.tile_width, options.tile_height, spec.halo);
  const i64 tiles = grid.size();

  // Plan every tile's input windows once; size the per-tile arena by the largest.
  std::vector<std::vector<InputPlan>> plans(static_cast<std::size_t>(tiles));
  std::vector<RasterInfo> input_info;
  for (const auto* in : inputs) input_info.push_back(in->info());
  i64 tile_bytes = 0;
  for (i64 id = 0; id < tiles; ++id) {
    const Tile t = grid.tile(id);
    auto& tp = plans[static_cast<std::size_t>(id)];
    for (std::size_t p = 0; p < inputs.size(); ++p) {
      const auto& port = spec.inputs[p];
      const i64 halo = port.halo >= 0 ? port.halo : spec.halo;
      const Rect window = port.window ? port.window(t) : t.core.expanded(halo);
      if (window.empty())
        fail_input("kernel '", spec.name, "' input '", port.name, "': empty window for tile ", id);
      tp.push_back(plan_input(port, input_info[p], window));
      if (tp.back().available.empty() && port.edge == EdgePolicy::Replicate)
        fail_input("kernel '", spec.name, "' input '", port.name, "': nothing to replicate for tile ", id);
    }
    tile_bytes = std::max(tile_bytes, tile_bytes_for(spec, inputs, outputs, t, tp));
  }
  tile_bytes = std::max<i64>(tile_bytes, kAlign);
  const i64 arena_bytes = std::max<i64>(tile_bytes - spec.extra_tile_bytes, kAlign);

  const int threads = options.threads > 0 ? options.threads
                                          : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  const i64 scratch_total = spec.scratch_bytes > 0 ? static_cast<i64>(threads) * buffer_size(spec.scratch_bytes) : 0;
  const i64 room = options.memory_budget - scratch_total;
  if (room < buffer_size(tile_bytes))
    fail_input("kernel '", spec.name, "': memory budget ", format_byte_size(options.memory_budget),
               " cannot hold one tile: a tile needs ", format_byte_size(tile_bytes), " plus ",
               format_byte_size(spec.scratch_bytes), " scratch per worker x ", threads,
               " workers; raise --memory to at least ", format_byte_size(buffer_size(tile_bytes) + scratch_total),
               " or use smaller tiles");
  const i64 wanted = options.max_tiles_in_flight > 0 ? options.max_tiles_in_flight : 2 * threads + 2;
  const int tokens = static_cast<int>(std::max<i64>(1, std::min({wanted, room / buffer_size(tile_bytes), tiles})));

  MemoryBudget budget(options.memory_budget);
  std::vector<Slot> slots(static_cast<std::size_t>(tokens));
  tbb::concurrent_bounded_queue<int> free_slots;
  for (int s = 0; s < tokens; ++s) free_slots.push(s);

  struct Scratch {
    Buffer bytes;
  };
  tbb::enumerable_thread_specific<Scratch> scratch;

  std::vector<std::unique_ptr<std::mutex>> source_locks, sink_locks;
  for (const auto* in : inputs) source_locks.push_back(in->concurrent_reads() ? nullptr : std::make_unique<std::mutex>());
  for (auto* out : outputs) sink_locks.push_back(out->concurrent_writes() ? nullptr : std::make_unique<std::mutex>());

  bool any_accumulate = false;
  for (const auto& o : spec.outputs) any_accumulate = any_accumulate || o.accumulate;

  std::mutex progress_mutex;
  i64 done = 0;

  auto read_inputs = [&](const Tile& t, Arena& arena, TileInputs& in) {
    const auto& tp = plans[static_cast<std::size_t>(t.id)];
    in.ports_.assign(inputs.size(), {});
    for (std::size_t p = 0; p < inputs.size(); ++p) {
      const auto& port = spec.inputs[p];
      for (int b = 0; b < port.bands; ++b) in.ports_[p].push_back(arena.take(port.type, tp[p].window));
    }
    // Staging comes after the kept buffers; it is reused for every band.
    std::byte* staging = arena.rest();
    for (std::size_t p = 0; p < inputs.size(); ++p) {
      const auto& port = spec.inputs[p];
      const InputPlan& plan = tp[p];
      const PixelType src_type = input_info[p].type;
      for (int b = 0; b < port.bands; ++b) {
        const AnyView& dst = in.ports_[p][static_cast<std::size_t>(b)];
        double fill = port.constant;
        if (port.edge == EdgePolicy::Nodata)
          fill = is_floating(port.type) ? std::numeric_limits<double>::quiet_NaN() : input_info[p].nodata.value_or(0.0);
        if (port.edge != EdgePolicy::Replicate && plan.available != plan.window) fill_constant(dst, fill);
        if (plan.available.empty()) continue;
        auto read = [&](const AnyView& v) {
          if (source_locks[p]) {
            std::lock_guard lock(*source_locks[p]);
            inputs[p]->read(b, plan.available, v);
          } else {
            inputs[p]->read(b, plan.available, v);
          }
        };
        visit_pixel_type(port.type, [&](auto tag) {
          using T = decltype(tag);
          View<T> view = dst.as<T>();
          if (!plan.staged) {
            read(AnyView::of(view.sub(plan.available)));
          } else {
            const AnyView stage{staging, src_type, plan.available, plan.available.width};
            read(stage);
            if (plan.window.contains(plan.available)) {
              convert_pixels(stage, AnyView::of(view.sub(plan.available)));
            } else {
              // Window entirely off the raster (Replicate): nearest pixels.
              const AnyView conv{staging + align_up(bytes_of(plan.available, src_type)), port.type, plan.available,
                                 plan.available.width};
              convert_pixels(stage, conv);
              replicate_from(view, View<const T>(conv.as<T>()));
              return;
            }
          }
          if (port.edge == EdgePolicy::Replicate && plan.available != plan.window)
            replicate_edges(view, plan.available);
        });
      }
    }
  };

  auto write_plain_outputs = [&](const Tile& t, const TileOutputs& out, std::byte* staging) {
    for (std::size_t o = 0; o < outputs.size(); ++o) {
      const auto& port = spec.outputs[o];
      if (port.accumulate) continue;
      const PixelType sink_type = outputs[o]->info().type;
      for (int b = 0; b < port.bands; ++b) {
        AnyView v = out.ports_[o][static_cast<std::size_t>(b)];
        if (sink_type != port.type) {
          const AnyView stage{staging, sink_type, v.rect, v.rect.width};
          convert_pixels(v, stage);
          v = stage;
        }
        if (sink_locks[o]) {
          std::lock_guard lock(*sink_locks[o]);
          outputs[o]->write(b, v);
        } else {
          outputs[o]->write(b, v);
        }
      }
    }
  };

  auto accumulate_outputs = [&](const Tile& t, const TileOutputs& out, std::byte* staging) {
    for (std::size_t o = 0; o < outputs.size(); ++o) {
      const auto& port = spec.outputs[o];
      if (!port.accumulate) continue;
      for (int b = 0; b < port.bands; ++b) {
        const AnyView& v = out.ports_[o][static_cast<std::size_t>(b)];
        const AnyView stage{staging, port.type, v.rect, v.rect.width};
        outputs[o]->read(b, v.rect, stage);
        visit_pixel_type(port.type, [&](auto tag) {
          using T = decltype(tag);
          if constexpr (std::is_floating_point_v<T>) {
            const View<const T> add = v.as<T>();
            const View<T> sum = stage.as<T>();
            for (i64 y = v.rect.y; y < v.rect.bottom(); ++y) {
              const T* a = add.row(y);
              T* s = sum.row(y);
              for (i64 x = 0; x < v.rect.width; ++x)
                if (!std::isnan(a[x])) s[x] += a[x];
            }
          }
        });
        outputs[o]->write(b, stage);
      }
    }
  };

  // Everything a tile holds lives in its slot, so the context of a running
  // tile can be rebuilt from (id, slot) in the serial accumulate node.
  struct TileState {
    TileInputs in;
    TileOutputs out;
    std::byte* staging = nullptr;
  };
  std::vector<TileState> states(static_cast<std::size_t>(tokens));

  auto run_tile = [&](i64 id) -> TileDone {
    const Tile t = grid.tile(id);
    int slot_index = -1;
    free_slots.pop(slot_index);  // never blocks: the limiter admits at most `tokens` tiles
    Slot& slot = slots[static_cast<std::size_t>(slot_index)];
    try {
      if (!slot.arena) {
        // The budget counts the kernel's own per-tile allocations
        // (extra_tile_bytes) too, but the arena holds only the engine's
        // buffers: a populated arena that included them would make them
        // resident twice.
        budget.reserve(buffer_size(tile_bytes));
        slot.arena = allocate_buffer(arena_bytes, /*populate=*/true);
        slot.size = arena_bytes;
      }
      auto& sc = scratch.local();
      if (spec.scratch_bytes > 0 && !sc.bytes) {
        budget.reserve(buffer_size(spec.scratch_bytes));
        sc.bytes = allocate_buffer(spec.scratch_bytes, /*populate=*/false);
      }
      Arena arena(slot.arena.get(), slot.size);
      TileState& st = states[static_cast<std::size_t>(slot_index)];
      read_inputs(t, arena, st.in);
      st.out.ports_.assign(outputs.size(), {});
      for (std::size_t o = 0; o < outputs.size(); ++o) {
        const auto& port = spec.outputs[o];
        const Rect r = port.accumulate ? t.read : t.core;
        for (int b = 0; b < port.bands; ++b) {
          st.out.ports_[o].push_back(arena.take(port.type, r));
          // Accumulating outputs start empty: pixels a kernel leaves add nothing.
          if (port.accumulate) fill_constant(st.out.ports_[o].back(), std::numeric_limits<double>::quiet_NaN());
        }
      }
      st.staging = arena.rest();
      TileContext ctx{t, tbb::this_task_arena::current_thread_index()};
      kernel.run(ctx, st.in, st.out, std::span<std::byte>(sc.bytes.get(), static_cast<std::size_t>(spec.scratch_bytes)));
      write_plain_outputs(t, st.out, st.staging);
    } catch (const KernelError&) {
      free_slots.push(slot_index);
      throw;
    } catch (const std::exception& e) {
      free_slots.push(slot_index);
      throw KernelError(spec.name, id, t.core, e.what());
    }
    return TileDone{id, slot_index};
  };

  auto finish_tile = [&](const TileDone& d) {
    if (any_accumulate) {
      const Tile t = grid.tile(d.id);
      TileState& st = states[static_cast<std::size_t>(d.slot)];
      try {
        accumulate_outputs(t, st.out, st.staging);
      } catch (const std::exception& e) {
        free_slots.push(d.slot);
        throw KernelError(spec.name, d.id, t.core, std::string("accumulating outputs: ") + e.what());
      }
    }
    free_slots.push(d.slot);
    std::lock_guard lock(progress_mutex);
    ++done;
    if (options.progress) options.progress(done, tiles);
  };

  tbb::task_arena arena(threads);
  arena.execute([&] {
    flow::graph g;
    i64 next = 0;
    flow::input_node<i64> source(g, [&](tbb::flow_control& fc) -> i64 {
      if (next >= tiles) {
        fc.stop();
        return 0;
      }
      return next++;
    });
    flow::limiter_node<i64> limiter(g, static_cast<std::size_t>(tokens));
    flow::function_node<i64, TileDone> work(g, flow::unlimited, run_tile);
    flow::function_node<TileDone, flow::continue_msg> finish(g, flow::serial, [&](const TileDone& d) {
      finish_tile(d);
      return flow::continue_msg();
    });
    flow::make_edge(source, limiter);
    flow::make_edge(limiter, work);
    flow::make_edge(finish, limiter.decrementer());
    // Accumulation must see tiles in id order (thread-count independent sums).
    std::unique_ptr<flow::sequencer_node<TileDone>> order;
    if (any_accumulate) {
      order = std::make_unique<flow::sequencer_node<TileDone>>(
          g, [](const TileDone& d) { return static_cast<std::size_t>(d.id); });
      flow::make_edge(work, *order);
      flow::make_edge(*order, finish);
    } else {
      flow::make_edge(work, finish);
    }
    source.activate();
    g.wait_for_all();
  });

  StreamSummary s;
  s.kernel = spec.name;
  s.tiles = tiles;
  s.threads = threads;
  s.tokens = tokens;
  s.tile_bytes = tile_bytes;
  s.scratch_bytes = spec.scratch_bytes;
  s.budget = options.memory_budget;
  s.accounted_peak = budget.peak();
  s.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return s;
}

}  // namespace tessera
