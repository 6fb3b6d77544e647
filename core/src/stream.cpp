#include "tessera/core/stream.hpp"

#include <oneapi/tbb/blocked_range.h>
#include <oneapi/tbb/flow_graph.h>
#include <oneapi/tbb/info.h>
#include <oneapi/tbb/parallel_for.h>
#include <oneapi/tbb/task_arena.h>

#include <chrono>
#include <cmath>
#include <limits>
#include <mutex>
#include <sstream>

#include "tessera/core/arena.hpp"
#include "tessera/core/budget.hpp"
#include "tessera/core/units.hpp"

namespace tessera {

namespace flow = tbb::flow;

void StreamOptions::validate() const {
  if (tile_width <= 0 || tile_height <= 0)
    fail_input("stream option tile size = ", tile_width, " x ", tile_height, ": both sides must be > 0");
  if (threads < 0) fail_input("stream option threads = ", threads, ": must be >= 0 (0 = all cores)");
  if (memory_budget <= 0) fail_input("stream option memory_budget = ", memory_budget, " bytes: must be > 0");
  if (max_tiles_in_flight < 0)
    fail_input("stream option max_tiles_in_flight = ", max_tiles_in_flight, ": must be >= 0 (0 = automatic)");
}

int StreamOptions::resolved_threads() const {
  return threads > 0 ? threads : std::max(1, tbb::info::default_concurrency());
}

std::string StreamSummary::brief() const {
  std::ostringstream out;
  out << kernel << ": " << tiles << " tiles of " << tile_width << "x" << tile_height << " in " << seconds << " s, "
      << threads << " threads, " << tokens << " tiles in flight x " << format_byte_size(tile_bytes);
  if (worker_bytes > 0) out << ", " << format_byte_size(worker_bytes) << " per worker";
  out << ", accounted peak " << format_byte_size(accounted_peak) << " of " << format_byte_size(budget);
  if (!fit.empty()) out << " (" << fit << ")";
  return out.str();
}

KernelError::KernelError(const TileSite& site, const std::string& what) : InternalError(what) { set_site(site); }

namespace {

// The rectangle of nearest raster pixels of window w: w clamped onto the
// extent (never empty for a non-empty extent).
Rect clamp_onto(const Rect& w, const Rect& extent) {
  auto clampv = [](i64 v, i64 lo, i64 hi) { return std::min(std::max(v, lo), hi); };
  const i64 x0 = clampv(w.x, extent.x, extent.right() - 1), x1 = clampv(w.right() - 1, extent.x, extent.right() - 1);
  const i64 y0 = clampv(w.y, extent.y, extent.bottom() - 1), y1 = clampv(w.bottom() - 1, extent.y, extent.bottom() - 1);
  return Rect{x0, y0, x1 - x0 + 1, y1 - y0 + 1};
}

i64 bytes_of(const Rect& r, PixelType t) { return r.area() * static_cast<i64>(pixel_size(t)); }

// Per input port and tile: where to read and what fills the rest.
struct InputPlan {
  Rect window;     // what the kernel sees (empty: nothing)
  Rect available;  // the raster pixels read (window clipped, or the nearest pixels for Replicate)
  bool staged = false;  // read into a staging area first (type conversion or available not inside window)
};

InputPlan plan_input(const InputPort& port, const RasterInfo& info, const Rect& window) {
  InputPlan p;
  p.window = window;
  if (window.empty()) return p;
  const Rect extent = info.extent();
  p.available = port.edge == EdgePolicy::Replicate ? clamp_onto(window, extent) : window.intersect(extent);
  p.staged = info.type != port.type || !window.contains(p.available);
  return p;
}

// The window of a port that the plan does not choose.
Rect default_window(const InputPort& port, i64 kernel_halo, const Tile& t, const Rect& raster) {
  const Rect w = t.core.expanded(port.halo >= 0 ? port.halo : kernel_halo);
  return port.window == Window::Clipped ? w.intersect(raster) : w;
}

void check_spec(const KernelSpec& spec, const std::vector<const RasterSource*>& inputs,
                const std::vector<RasterSink*>& outputs, const Rect& extent, bool has_plan) {
  const std::string& k = spec.name;
  if (spec.halo < 0) fail_input("kernel '", k, "': halo must be >= 0, got ", spec.halo);
  if (spec.tile_bytes < 0 || spec.worker_bytes < 0 || spec.min_tile < 0)
    fail_input("kernel '", k, "': tile_bytes, worker_bytes and min_tile must be >= 0");
  if (inputs.size() != spec.inputs.size())
    fail_input("kernel '", k, "' has ", spec.inputs.size(), " input ports, got ", inputs.size(), " rasters");
  if (outputs.size() != spec.outputs.size())
    fail_input("kernel '", k, "' has ", spec.outputs.size(), " output ports, got ", outputs.size(), " rasters");
  for (std::size_t p = 0; p < inputs.size(); ++p) {
    TESSERA_ASSERT(inputs[p] != nullptr, "kernel '", k, "': null input ", p);
    const RasterInfo info = inputs[p]->info();
    const auto& port = spec.inputs[p];
    if (port.bands < 1 || port.first_band < 0 || info.bands < port.first_band + port.bands)
      fail_input("kernel '", k, "' input '", port.name, "' reads band(s) ", port.first_band + 1, "..",
                 port.first_band + port.bands, ", ", inputs[p]->describe(), " has ", info.bands);
    if (info.width <= 0 || info.height <= 0)
      fail_input("kernel '", k, "' input '", port.name, "': ", inputs[p]->describe(), " is empty");
    TESSERA_ASSERT(port.window != Window::Planned || has_plan, "kernel '", k, "' input '", port.name,
                   "' has a planned window but the kernel has no plan step");
    TESSERA_ASSERT(!port.in_plan || (port.window != Window::Planned && has_plan), "kernel '", k, "' input '",
                   port.name, "' is read for the plan: it needs a plan step and a Padded or Clipped window");
  }
  for (std::size_t o = 0; o < outputs.size(); ++o) {
    TESSERA_ASSERT(outputs[o] != nullptr, "kernel '", k, "': null output ", o);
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

// A tile's buffers in its arena, in one order that sizing (on a counting
// arena) and running share: the input bands of the ports read, the output
// bands, then one staging area reused for every conversion.
struct TileBuffers {
  TileInputs in;
  TileOutputs out;
  std::byte* staging = nullptr;
  i64 access_bytes = 0;  // file windows a read or write holds meanwhile (not in the arena)
};

class Layout {
 public:
  Layout(const KernelSpec& spec, const std::vector<const RasterSource*>& inputs,
         const std::vector<RasterSink*>& outputs)
      : spec_(spec), inputs_(inputs), outputs_(outputs) {
    for (const auto* in : inputs) input_info_.push_back(in->info());
    for (const auto* out : outputs) output_info_.push_back(out->info());
  }

  const RasterInfo& input_info(std::size_t p) const { return input_info_[p]; }
  const RasterInfo& output_info(std::size_t o) const { return output_info_[o]; }

  // Carves the input bands (every port; an empty window gives empty views)
  // and, with `with_outputs`, the output bands. On a counting arena only sizes.
  TileBuffers carve(Arena& arena, const Tile& t, const std::vector<InputPlan>& plans, bool with_outputs) const {
    TileBuffers b;
    b.in.ports_.assign(inputs_.size(), {});
    i64 staging = 0;
    for (std::size_t p = 0; p < inputs_.size(); ++p) {
      const auto& port = spec_.inputs[p];
      const InputPlan& ip = plans[p];
      for (int band = 0; band < port.bands; ++band) {
        void* data = arena.take_bytes(bytes_of(ip.window, port.type));
        b.in.ports_[p].push_back(AnyView{data, port.type, ip.window, ip.window.width});
      }
      if (ip.staged) {
        i64 stage = align_up(bytes_of(ip.available, input_info_[p].type));
        // A window off the raster converts the nearest pixels in a second area.
        if (!ip.window.contains(ip.available)) stage += bytes_of(ip.available, port.type);
        staging = std::max(staging, stage);
      }
      b.access_bytes = std::max(b.access_bytes, inputs_[p]->access_bytes(ip.available));
    }
    if (with_outputs) {
      b.out.ports_.assign(outputs_.size(), {});
      for (std::size_t o = 0; o < outputs_.size(); ++o) {
        const auto& port = spec_.outputs[o];
        const Rect r = port.accumulate ? t.read : t.core;
        for (int band = 0; band < port.bands; ++band) {
          void* data = arena.take_bytes(bytes_of(r, port.type));
          b.out.ports_[o].push_back(AnyView{data, port.type, r, r.width});
        }
        const PixelType sink_type = output_info_[o].type;
        if (port.accumulate || sink_type != port.type) staging = std::max(staging, bytes_of(r, sink_type));
        b.access_bytes = std::max(b.access_bytes, outputs_[o]->access_bytes(r));
      }
    }
    if (staging > 0) b.staging = static_cast<std::byte*>(arena.take_bytes(staging));
    return b;
  }

  // Reads port p over its plan into its bands (edge policy applied).
  void read(std::size_t p, const InputPlan& plan, const std::vector<AnyView>& bands, std::byte* staging,
            std::mutex* lock) const {
    const auto& port = spec_.inputs[p];
    const PixelType src_type = input_info_[p].type;
    for (int b = 0; b < port.bands; ++b) {
      const AnyView& dst = bands[static_cast<std::size_t>(b)];
      if (plan.window.empty()) continue;
      double fill = port.constant;
      if (port.edge == EdgePolicy::Nodata)
        fill = is_floating(port.type) ? std::numeric_limits<double>::quiet_NaN() : input_info_[p].nodata.value_or(0.0);
      if (port.edge != EdgePolicy::Replicate && plan.available != plan.window) fill_constant(dst, fill);
      if (plan.available.empty()) continue;
      auto read_raw = [&](const AnyView& v) {
        if (lock) {
          std::lock_guard guard(*lock);
          inputs_[p]->read(port.first_band + b, plan.available, v);
        } else {
          inputs_[p]->read(port.first_band + b, plan.available, v);
        }
      };
      visit_pixel_type(port.type, [&](auto tag) {
        using T = decltype(tag);
        View<T> view = dst.as<T>();
        if (!plan.staged) {
          read_raw(AnyView::of(view.sub(plan.available)));
        } else {
          const AnyView stage{staging, src_type, plan.available, plan.available.width};
          read_raw(stage);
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
        if (port.edge == EdgePolicy::Replicate && plan.available != plan.window) replicate_edges(view, plan.available);
      });
    }
  }

 private:
  const KernelSpec& spec_;
  const std::vector<const RasterSource*>& inputs_;
  const std::vector<RasterSink*>& outputs_;
  std::vector<RasterInfo> input_info_, output_info_;
};

// The engine's bookkeeping of one grid: each tile's input plans and the
// largest needs over the tiles.
struct GridPlan {
  TileGrid grid;
  std::vector<std::vector<InputPlan>> inputs;  // [tile][port]
  i64 arena_bytes = 0;   // the largest tile arena
  i64 tile_bytes = 0;    // accounted per tile: the arena (whole pages) + the largest file access + kernel bytes
  i64 worker_bytes = 0;
  i64 plan_arena_bytes = 0;  // one planning worker's arena
  i64 plan_bytes = 0;        // ... as accounted
  int plan_workers = 0;
  double plan_seconds = 0;
};

constexpr i64 kGuardBytes = 64;

// The free tile slots, last freed first: the next tile reuses the arena that
// is still in the caches (a queue would cycle through every slot's memory:
// `tessera bench engine`, 5000^2 chip copy on 2 threads, 6 tiles in flight:
// round robin ran at 0.73 of the plain loop's speed, last freed first at
// 0.96-1.04).
class SlotStack {
 public:
  explicit SlotStack(int n) {
    for (int s = n - 1; s >= 0; --s) free_.push_back(s);
  }
  int pop() {
    std::lock_guard lock(mutex_);
    TESSERA_ASSERT(!free_.empty(), "no free tile slot: more tiles in flight than tokens");
    const int s = free_.back();
    free_.pop_back();
    return s;
  }
  void push(int s) {
    std::lock_guard lock(mutex_);
    free_.push_back(s);
  }

 private:
  std::mutex mutex_;
  std::vector<int> free_;
};

TileSite site_of(const KernelSpec& spec, const Tile& t, const char* stage = "") {
  return TileSite{spec.name, t.id, t.core, stage};
}

// Runs `body`, attaching the tile's site to whatever it throws.
template <class Body>
void at_site(const KernelSpec& spec, const Tile& t, const char* stage, Body&& body) {
  try {
    body();
  } catch (Error& e) {
    e.set_site(site_of(spec, t, stage));
    throw;
  } catch (const std::exception& e) {
    throw KernelError(site_of(spec, t, stage), e.what());
  }
}

std::string guard_violation(const Arena& arena, const TileBuffers& b, const KernelSpec& spec) {
  const std::string where = arena.check_guards();
  if (where.empty()) return {};
  // Name the buffer: pieces are taken inputs first, then outputs, then staging.
  const auto k = static_cast<std::size_t>(std::stoul(where.substr(6)));
  std::size_t i = 0;
  for (std::size_t p = 0; p < b.in.ports_.size(); ++p)
    for (std::size_t band = 0; band < b.in.ports_[p].size(); ++band, ++i)
      if (i == k) return "input '" + spec.inputs[p].name + "' band " + std::to_string(band) + ": " + where;
  for (std::size_t o = 0; o < b.out.ports_.size(); ++o)
    for (std::size_t band = 0; band < b.out.ports_[o].size(); ++band, ++i)
      if (i == k) return "output '" + spec.outputs[o].name + "' band " + std::to_string(band) + ": " + where;
  return "the staging area: " + where;
}

class Engine {
 public:
  Engine(detail::ErasedKernel& kernel, const std::vector<const RasterSource*>& inputs,
         const std::vector<RasterSink*>& outputs, const StreamOptions& options, const Rect& extent)
      : kernel_(kernel), spec_(kernel.spec()), inputs_(inputs), outputs_(outputs), options_(options),
        extent_(extent), layout_(spec_, inputs, outputs) {
    for (const auto* in : inputs)
      source_locks_.push_back(in->concurrent_reads() ? nullptr : std::make_unique<std::mutex>());
    for (auto* out : outputs) sink_locks_.push_back(out->concurrent_writes() ? nullptr : std::make_unique<std::mutex>());
    guards_ = options.check_footprint ? kGuardBytes : 0;
  }

  StreamSummary run() {
    const auto start = std::chrono::steady_clock::now();
    const int requested = options_.resolved_threads();
    i64 tw = options_.tile_width, th = options_.tile_height;
    std::string fit;
    int workers = 0;
    GridPlan gp = plan_grid(tw, th, requested);
    for (;;) {
      workers = gp.plan_workers > 0 ? fit_workers(gp, requested) : 0;
      if (workers > 0) break;
      const i64 side = std::min(tw, th);
      if (spec_.min_tile == 0 || side / 2 < spec_.min_tile || side <= 1) fail_budget(gp, tw, th);
      if (fit.empty()) fit = "tiles of " + std::to_string(tw) + "x" + std::to_string(th) + " did not fit";
      tw = std::max<i64>(1, (tw + 1) / 2);
      th = std::max<i64>(1, (th + 1) / 2);
      gp = plan_grid(tw, th, requested);
    }
    if (!fit.empty()) fit += "; using tiles of " + std::to_string(tw) + "x" + std::to_string(th);
    if (workers < requested) {
      if (!fit.empty()) fit += ", ";
      fit += std::to_string(workers) + " of " + std::to_string(requested) + " workers fit";
    }

    const i64 tiles = gp.grid.size();
    const i64 state_bytes = gp.worker_bytes > 0 ? page_buffer_size(gp.worker_bytes) : 0;
    const i64 room = options_.memory_budget - workers * state_bytes;
    const i64 wanted = options_.max_tiles_in_flight > 0 ? options_.max_tiles_in_flight : 2 * workers + 2;
    const int tokens = static_cast<int>(std::max<i64>(1, std::min({wanted, room / gp.tile_bytes, tiles})));

    stream_grid(gp, workers, tokens, state_bytes);

    StreamSummary s;
    s.kernel = spec_.name;
    s.tiles = tiles;
    s.tile_width = tw;
    s.tile_height = th;
    s.threads = workers;
    s.tokens = tokens;
    s.tile_bytes = gp.tile_bytes;
    s.worker_bytes = gp.worker_bytes;
    s.plan_bytes = gp.plan_bytes;
    s.budget = options_.memory_budget;
    s.accounted_peak = std::max(peak_, gp.plan_workers > 0 ? plan_peak_ : 0);
    s.fit = fit;
    s.plan_seconds = gp.plan_seconds;
    s.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    return s;
  }

 private:
  // Cuts the grid, plans its tiles (when the kernel plans) and measures them.
  GridPlan plan_grid(i64 tw, i64 th, int requested) {
    GridPlan gp{TileGrid(extent_, tw, th, spec_.halo)};
    const i64 tiles = gp.grid.size();
    kernel_.begin(tiles);
    std::vector<const TilePlan*> tile_plans(static_cast<std::size_t>(tiles), nullptr);
    gp.plan_workers = requested;
    if (kernel_.has_plan() && !plan_tiles(gp, requested, tile_plans)) {
      gp.plan_workers = 0;
      return gp;
    }
    gp.inputs.resize(static_cast<std::size_t>(tiles));
    gp.worker_bytes = spec_.worker_bytes;
    i64 access = 0, kernel_bytes = 0;
    for (i64 id = 0; id < tiles; ++id) {
      const Tile t = gp.grid.tile(id);
      const TilePlan* tp = tile_plans[static_cast<std::size_t>(id)];
      auto& ips = gp.inputs[static_cast<std::size_t>(id)];
      for (std::size_t p = 0; p < inputs_.size(); ++p) {
        const auto& port = spec_.inputs[p];
        Rect window;
        if (port.window == Window::Planned) {
          TESSERA_ASSERT(tp && tp->windows.size() > p, "kernel '", spec_.name, "': the plan of tile ", id,
                         " gives no window for input '", port.name, "'");
          window = tp->windows[p];
        } else {
          window = default_window(port, spec_.halo, t, layout_.input_info(p).extent());
        }
        ips.push_back(plan_input(port, layout_.input_info(p), window));
        if (!window.empty() && ips.back().available.empty() && port.edge == EdgePolicy::Replicate)
          fail_input("kernel '", spec_.name, "' input '", port.name, "': nothing to replicate for tile ", id);
      }
      Arena count(nullptr, 0, guards_);
      const TileBuffers b = layout_.carve(count, t, ips, true);
      gp.arena_bytes = std::max(gp.arena_bytes, count.used());
      access = std::max(access, b.access_bytes);
      kernel_bytes = std::max(kernel_bytes, tp && tp->tile_bytes >= 0 ? tp->tile_bytes : spec_.tile_bytes);
      if (tp) gp.worker_bytes = std::max(gp.worker_bytes, tp->worker_bytes);
    }
    gp.tile_bytes = page_buffer_size(gp.arena_bytes) + access + kernel_bytes;
    return gp;
  }

  // The plan pass: every tile's plan, with its in_plan ports read. False
  // when not even one planning worker fits the budget.
  bool plan_tiles(GridPlan& gp, int requested, std::vector<const TilePlan*>& tile_plans) {
    const auto start = std::chrono::steady_clock::now();
    const i64 tiles = gp.grid.size();
    // What a planning worker reads: the in_plan ports over their windows.
    auto plan_inputs = [&](const Tile& t) {
      std::vector<InputPlan> ips(inputs_.size());
      for (std::size_t p = 0; p < inputs_.size(); ++p) {
        const auto& port = spec_.inputs[p];
        if (port.in_plan)
          ips[p] = plan_input(port, layout_.input_info(p), default_window(port, spec_.halo, t, layout_.input_info(p).extent()));
      }
      return ips;
    };
    bool reads = false;
    for (const auto& port : spec_.inputs) reads = reads || port.in_plan;
    if (reads) {
      i64 access = 0;
      for (i64 id = 0; id < tiles; ++id) {
        const Tile t = gp.grid.tile(id);
        Arena count(nullptr, 0, guards_);
        const TileBuffers b = layout_.carve(count, t, plan_inputs(t), false);
        gp.plan_arena_bytes = std::max(gp.plan_arena_bytes, count.used());
        access = std::max(access, b.access_bytes);
      }
      gp.plan_bytes = page_buffer_size(gp.plan_arena_bytes) + access;
    }
    const int workers = reads ? static_cast<int>(std::min<i64>(requested, options_.memory_budget / gp.plan_bytes))
                              : requested;
    if (workers < 1) return false;
    gp.plan_workers = workers;

    MemoryBudget budget(options_.memory_budget);
    std::vector<PageBuffer> arenas(static_cast<std::size_t>(workers));
    tbb::task_arena arena(workers);
    arena.execute([&] {
      tbb::parallel_for(tbb::blocked_range<i64>(0, tiles, 1), [&](const tbb::blocked_range<i64>& range) {
        for (i64 id = range.begin(); id < range.end(); ++id) {
          const Tile t = gp.grid.tile(id);
          at_site(spec_, t, "planning", [&] {
            TileInputs in;
            if (reads) {
              const int w = tbb::this_task_arena::current_thread_index();
              TESSERA_ASSERT(w >= 0 && w < workers, "planning worker ", w, " of ", workers);
              PageBuffer& buf = arenas[static_cast<std::size_t>(w)];
              if (!buf) {
                budget.reserve(gp.plan_bytes);
                buf = PageBuffer(gp.plan_arena_bytes);
              }
              const std::vector<InputPlan> ips = plan_inputs(t);
              Arena a(buf.data(), buf.size(), guards_);
              TileBuffers b = layout_.carve(a, t, ips, false);
              for (std::size_t p = 0; p < inputs_.size(); ++p)
                if (spec_.inputs[p].in_plan) layout_.read(p, ips[p], b.in.ports_[p], b.staging, source_locks_[p].get());
              in = std::move(b.in);
            } else {
              in.ports_.assign(inputs_.size(), {});
            }
            tile_plans[static_cast<std::size_t>(id)] = &kernel_.plan(PlanContext{t, in});
          });
        }
      });
    });
    plan_peak_ = budget.peak();
    gp.plan_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    return true;
  }

  // The most workers (<= requested) whose state fits beside one tile.
  int fit_workers(const GridPlan& gp, int requested) const {
    const i64 state = gp.worker_bytes > 0 ? page_buffer_size(gp.worker_bytes) : 0;
    for (int w = requested; w >= 1; --w)
      if (options_.memory_budget - w * state >= gp.tile_bytes) return w;
    return 0;
  }

  [[noreturn]] void fail_budget(const GridPlan& gp, i64 tw, i64 th) const {
    const i64 state = gp.worker_bytes > 0 ? page_buffer_size(gp.worker_bytes) : 0;
    if (gp.plan_workers == 0)
      fail_input("kernel '", spec_.name, "': memory budget ", format_byte_size(options_.memory_budget),
                 " cannot hold one tile's planning reads (", format_byte_size(gp.plan_bytes), " for tiles of ", tw,
                 "x", th, "); raise --memory to at least ", format_byte_size(gp.plan_bytes),
                 spec_.min_tile == 0 ? " or use smaller tiles" : "");
    fail_input("kernel '", spec_.name, "': memory budget ", format_byte_size(options_.memory_budget),
               " cannot hold one tile: a tile of ", tw, "x", th, " needs ", format_byte_size(gp.tile_bytes), " plus ",
               format_byte_size(state), " of state for one worker; raise --memory to at least ",
               format_byte_size(gp.tile_bytes + state), spec_.min_tile == 0 ? " or use smaller tiles" : "");
  }

  struct TileDone {
    i64 id = 0;
    int slot = -1;
  };

  void stream_grid(const GridPlan& gp, int workers, int tokens, i64 state_bytes) {
    const i64 tiles = gp.grid.size();
    kernel_.slots(tokens);
    MemoryBudget budget(options_.memory_budget);
    struct Slot {
      PageBuffer arena;
      TileBuffers buffers;
      std::unique_ptr<Arena> carver;
    };
    std::vector<Slot> slots(static_cast<std::size_t>(tokens));
    SlotStack free_slots(tokens);
    std::vector<std::shared_ptr<void>> states(static_cast<std::size_t>(workers));

    bool any_accumulate = false;
    for (const auto& o : spec_.outputs) any_accumulate = any_accumulate || o.accumulate;
    const bool ordered = any_accumulate || kernel_.has_summary();

    std::mutex progress_mutex;
    i64 done = 0;

    auto run_tile = [&](i64 id) -> TileDone {
      const Tile t = gp.grid.tile(id);
      int slot_index = -1;
      slot_index = free_slots.pop();  // never empty: the limiter admits at most `tokens` tiles
      Slot& slot = slots[static_cast<std::size_t>(slot_index)];
      try {
        at_site(spec_, t, "", [&] {
          if (!slot.arena) {
            // The budget counts the kernel's own per-tile allocations too,
            // but the arena holds only the engine's buffers: a populated
            // arena that included them would make them resident twice.
            budget.reserve(gp.tile_bytes);
            slot.arena = PageBuffer(gp.arena_bytes, /*populate=*/true);
          }
          const int worker = tbb::this_task_arena::current_thread_index();
          TESSERA_ASSERT(worker >= 0 && worker < workers, "worker ", worker, " of ", workers);
          auto& state = states[static_cast<std::size_t>(worker)];
          if (!state) {
            budget.reserve(state_bytes);
            state = kernel_.make_state(WorkerContext{worker, gp.worker_bytes, gp.grid.tile_width(),
                                                     gp.grid.tile_height()});
          }
          const auto& ips = gp.inputs[static_cast<std::size_t>(id)];
          slot.carver = std::make_unique<Arena>(slot.arena.data(), slot.arena.size(), guards_);
          slot.buffers = layout_.carve(*slot.carver, t, ips, true);
          TileBuffers& b = slot.buffers;
          for (std::size_t p = 0; p < inputs_.size(); ++p)
            layout_.read(p, ips[p], b.in.ports_[p], b.staging, source_locks_[p].get());
          for (std::size_t o = 0; o < outputs_.size(); ++o)
            if (spec_.outputs[o].accumulate)  // pixels a kernel leaves add nothing
              for (const AnyView& v : b.out.ports_[o]) fill_constant(v, std::numeric_limits<double>::quiet_NaN());
          kernel_.run(t, worker, state.get(), b.in, b.out, slot_index);
          if (guards_ > 0) {
            const std::string bad = guard_violation(*slot.carver, b, spec_);
            TESSERA_ASSERT(bad.empty(), "footprint violation: the kernel wrote outside ", bad);
          }
          write_plain_outputs(b);
        });
      } catch (...) {
        free_slots.push(slot_index);
        throw;
      }
      return TileDone{id, slot_index};
    };

    auto finish_tile = [&](const TileDone& d) {
      Slot& slot = slots[static_cast<std::size_t>(d.slot)];
      try {
        const Tile t = gp.grid.tile(d.id);
        at_site(spec_, t, "", [&] {
          if (any_accumulate) accumulate_outputs(slot.buffers);
          kernel_.fold(d.slot);
        });
      } catch (...) {
        free_slots.push(d.slot);
        throw;
      }
      free_slots.push(d.slot);
      std::lock_guard lock(progress_mutex);
      ++done;
      if (options_.progress) options_.progress(done, tiles);
    };

    tbb::task_arena arena(workers);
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
      // Accumulation and summaries see tiles in id order (thread-count
      // independent sums).
      std::unique_ptr<flow::sequencer_node<TileDone>> order;
      if (ordered) {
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
    peak_ = budget.peak();
  }

  void write_plain_outputs(const TileBuffers& b) {
    for (std::size_t o = 0; o < outputs_.size(); ++o) {
      const auto& port = spec_.outputs[o];
      if (port.accumulate) continue;
      const PixelType sink_type = layout_.output_info(o).type;
      for (int band = 0; band < port.bands; ++band) {
        AnyView v = b.out.ports_[o][static_cast<std::size_t>(band)];
        if (sink_type != port.type) {
          const AnyView stage{b.staging, sink_type, v.rect, v.rect.width};
          convert_pixels(v, stage);
          v = stage;
        }
        if (sink_locks_[o]) {
          std::lock_guard lock(*sink_locks_[o]);
          outputs_[o]->write(band, v);
        } else {
          outputs_[o]->write(band, v);
        }
      }
    }
  }

  void accumulate_outputs(const TileBuffers& b) {
    for (std::size_t o = 0; o < outputs_.size(); ++o) {
      const auto& port = spec_.outputs[o];
      if (!port.accumulate) continue;
      for (int band = 0; band < port.bands; ++band) {
        const AnyView& v = b.out.ports_[o][static_cast<std::size_t>(band)];
        const AnyView stage{b.staging, port.type, v.rect, v.rect.width};
        outputs_[o]->read(band, v.rect, stage);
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
        outputs_[o]->write(band, stage);
      }
    }
  }

  detail::ErasedKernel& kernel_;
  const KernelSpec& spec_;
  const std::vector<const RasterSource*>& inputs_;
  const std::vector<RasterSink*>& outputs_;
  const StreamOptions& options_;
  Rect extent_;
  Layout layout_;
  std::vector<std::unique_ptr<std::mutex>> source_locks_, sink_locks_;
  i64 guards_ = 0;
  i64 peak_ = 0, plan_peak_ = 0;
};

}  // namespace

namespace detail {

StreamSummary run_stream(ErasedKernel& kernel, const std::vector<const RasterSource*>& inputs,
                         const std::vector<RasterSink*>& outputs, const StreamOptions& options) {
  const KernelSpec& spec = kernel.spec();
  try {
    options.validate();
  } catch (const InputError& e) {
    fail_input("stream '", spec.name, "': ", e.message());
  }
  Rect extent = options.extent;
  if (extent.empty()) {
    if (!outputs.empty()) extent = outputs.front()->info().extent();
    else if (!inputs.empty()) extent = inputs.front()->info().extent();
    else fail_input("stream '", spec.name, "': no rasters and no extent given");
  }
  check_spec(spec, inputs, outputs, extent, kernel.has_plan());
  Engine engine(kernel, inputs, outputs, options, extent);
  return engine.run();
}

}  // namespace detail

}  // namespace tessera
