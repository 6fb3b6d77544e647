// Tile kernels: the unit of work the streaming engine schedules.
//
// A kernel is a pure function from input tile views to output tile views
// plus a declared footprint (KernelSpec). The engine, not the kernel, cuts
// the tiles, reads each input over the tile's window, fills what lies
// outside the raster per the port's EdgePolicy, writes the outputs and
// bounds the bytes in flight (stream.hpp). A kernel indexes its views in
// global chip coordinates (View::operator()(x, y)).
//
// A Kernel<Summary, State, Plan> is an aggregate of four parts, all but
// `run` optional:
//
//   spec        name, ports, halo, the bytes the kernel holds itself;
//   plan        per tile, before any pixel of the main pass moves: the
//               tile's data-dependent input windows (Window::Planned ports)
//               and memory needs (TilePlan), computed by the engine from its
//               own grid inside the budget. Ports marked in_plan are read
//               for the plan step (e.g. a remap reads its map tile to find the
//               source window). A Plan type derived from TilePlan carries
//               whatever else run() needs of the plan (kept by the engine
//               for every tile: keep it small);
//   make_state  per worker thread, once, on its first tile: scratch the
//               kernel reuses for every tile the worker runs (libvips'
//               start); destroyed when stream() returns (stop). Its size is
//               declared (KernelSpec::worker_bytes, or the largest
//               TilePlan::worker_bytes) and counted in the budget;
//   run         one tile: reads TileInputs, writes TileOutputs, returns the
//               tile's Summary. The engine combines the summaries with
//               Summary::operator+= in tile-id order and returns the total
//               from stream(), so it does not depend on the thread count.
//               No atomics or shared mutable state in kernels.
//
// Footprints:
//   * input port p is read over a window: Padded (the core grown by the
//     port's halo, or the kernel's when the port's is -1; the part outside the
//     raster is filled per EdgePolicy), Clipped (the same clipped to the
//     raster) or Planned (TilePlan::windows[p], any rect; empty means the
//     tile needs nothing of that input and gets an empty view);
//   * output ports are written over the tile's core; an accumulating output
//     (OutputPort::accumulate) is written over its padded rect instead (core +
//     halo, clipped to the raster) and the engine adds the tile's values into
//     the sink in tile-id order, skipping NaN;
//   * debug builds check the footprint (StreamOptions::check_footprint):
//     views assert on pixels outside their rect, and guard bytes around every
//     tile buffer catch writes through raw pointers; a violation fails the
//     job naming the kernel, the tile and the buffer.
//
// Lifetime: stream() copies nothing of the kernel and uses it only during the
// call; a kernel's functions must own what they capture by the time stream()
// runs (capture by value what a function builds locally).
//
// Example (docs/engine.md has more):
//
//   Kernel<> box{
//       .spec = {.name = "box3", .halo = 1,
//                .inputs = {{.name = "image"}}, .outputs = {{.name = "smooth"}}},
//       .run = [](const auto& ctx, const TileInputs& in, const TileOutputs& out) {
//         View<const float> src = in.get<float>(0);
//         View<float> dst = out.get<float>(0);  // ctx.tile.core
//         ...
//       }};
#pragma once

#include <cstddef>
#include <functional>
#include <string>
#include <type_traits>
#include <vector>

#include "tessera/core/image.hpp"
#include "tessera/core/raster_source.hpp"
#include "tessera/core/tile_grid.hpp"

namespace tessera {

// What an input tile holds where its window leaves the raster.
enum class EdgePolicy {
  Replicate,  // the nearest pixel of the raster (clamp-to-edge)
  Constant,   // InputPort::constant
  Nodata,     // NaN for float ports, else the source's nodata (or 0)
};

// Which pixels of an input a tile sees (see the header comment).
enum class Window { Padded, Clipped, Planned };

struct InputPort {
  std::string name;
  PixelType type = PixelType::F32;  // pixels are converted from the source's type
  int bands = 1;                    // bands first_band .. first_band + bands - 1 of the source
  int first_band = 0;
  i64 halo = -1;                    // -1: the kernel's halo
  EdgePolicy edge = EdgePolicy::Replicate;
  double constant = 0;
  Window window = Window::Padded;
  bool in_plan = false;             // also read for the plan step (Padded or Clipped only)
};

struct OutputPort {
  std::string name;
  PixelType type = PixelType::F32;
  int bands = 1;
  bool accumulate = false;
};

struct KernelSpec {
  std::string name;
  i64 halo = 0;
  std::vector<InputPort> inputs;
  std::vector<OutputPort> outputs;
  // Memory the kernel allocates per tile itself (a plan may set it per tile).
  i64 tile_bytes = 0;
  // Bytes of per-worker state (a plan may ask for more per tile).
  i64 worker_bytes = 0;
  // When the budget cannot hold the requested tiles, the engine may shrink
  // them down to this side (pixels); 0: the caller's tile size is part of
  // the method and must not change.
  i64 min_tile = 0;
};

// What the engine needs of a tile's plan.
struct TilePlan {
  std::vector<Rect> windows;  // per input port; used for Window::Planned ports
  i64 tile_bytes = -1;        // the kernel's own per-tile bytes; -1: spec.tile_bytes
  i64 worker_bytes = 0;       // state a worker needs to run this tile
};

class TileInputs {
 public:
  // Band b of input port p, over the port's window.
  template <class T>
  View<const T> get(int port, int band = 0) const {
    return View<const T>(view(port, band).template as<T>());
  }
  const AnyView& view(int port, int band = 0) const;
  int ports() const { return static_cast<int>(ports_.size()); }

  // Engine side.
  std::vector<std::vector<AnyView>> ports_;
};

class TileOutputs {
 public:
  template <class T>
  View<T> get(int port, int band = 0) const {
    return view(port, band).template as<T>();
  }
  const AnyView& view(int port, int band = 0) const;
  int ports() const { return static_cast<int>(ports_.size()); }

  // Engine side.
  std::vector<std::vector<AnyView>> ports_;
};

// What the plan step sees: the tile, and its in_plan input ports (the other
// ports hold no bands).
struct PlanContext {
  const Tile& tile;
  const TileInputs& in;
};

// What make_state sees.
struct WorkerContext {
  int worker = 0;            // 0 .. workers-1
  i64 worker_bytes = 0;      // the most any tile of the job needs
  i64 tile_width = 0, tile_height = 0;  // the grid's tile size
};

struct NoState {};
struct NoSummary {
  void operator+=(const NoSummary&) {}
};

// What run() sees of the tile it runs on.
template <class State = NoState, class Plan = TilePlan>
struct TileContext {
  const Tile& tile;
  int worker;         // stable for a worker thread
  const Plan& plan;   // a default Plan when the kernel has no plan step
  State& state;
};

template <class Summary = NoSummary, class State = NoState, class Plan = TilePlan>
struct Kernel {
  static_assert(std::is_base_of_v<TilePlan, Plan>, "a kernel's Plan type must derive from TilePlan");
  static_assert(std::is_default_constructible_v<Summary> && std::is_copy_assignable_v<Summary>,
                "a Summary is default-constructible and copyable");
  using SummaryType = Summary;
  using StateType = State;
  using PlanType = Plan;
  using Result = std::conditional_t<std::is_same_v<Summary, NoSummary>, void, Summary>;

  KernelSpec spec;
  std::function<Plan(const PlanContext&)> plan;
  std::function<State(const WorkerContext&)> make_state;  // empty: State{}
  std::function<Result(const TileContext<State, Plan>&, const TileInputs&, const TileOutputs&)> run;
};

}  // namespace tessera
