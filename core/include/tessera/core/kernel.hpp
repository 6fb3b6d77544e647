// Tile kernels: the unit of work the streaming engine schedules.
//
// A kernel is a pure function from input tile views to output tile views
// plus a declared footprint (KernelSpec). The engine, not the kernel, cuts
// tiles, reads each input over the tile's core grown by the halo, fills the
// part outside the input raster according to the port's EdgePolicy, hands the
// kernel per-worker scratch memory, and writes the outputs. A kernel indexes
// its views in global chip coordinates (View::operator()(x, y)).
//
// Footprints:
//   * input port p is read over in_rect = core grown by halo (spec.halo, or
//     the port's own halo when >= 0), or over port.window(tile) when given
//     (data-dependent windows, such as the secondary image of a stereo pair);
//   * output ports are written over the tile's core; an accumulating output
//     (OutputPort::accumulate) is written over its padded rect instead (core +
//     halo, clipped to the raster) and the engine adds the tile's values into
//     the sink in tile-id order, skipping NaN (so results do not depend on the
//     thread count);
//   * scratch_bytes per worker, allocated once per worker thread and reused
//     for every tile that worker runs (never per tile);
//   * extra_tile_bytes: memory the kernel allocates per tile itself, counted
//     against the budget like the tile buffers.
//
// A new kernel is tens of lines: fill a KernelSpec and pass a lambda to
// make_kernel(), or derive from TileKernel.
#pragma once

#include <cstddef>
#include <functional>
#include <memory>
#include <span>
#include <string>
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

struct InputPort {
  std::string name;
  PixelType type = PixelType::F32;  // pixels are converted from the source's type
  int bands = 1;                    // the first `bands` bands of the source
  i64 halo = -1;                    // -1: the kernel's halo
  EdgePolicy edge = EdgePolicy::Replicate;
  double constant = 0;
  // Optional data-dependent window (in the input raster's coordinates); the
  // engine evaluates it once per tile before the work starts to size buffers.
  std::function<Rect(const Tile&)> window;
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
  i64 scratch_bytes = 0;     // per worker, allocated once
  i64 extra_tile_bytes = 0;  // allocated by the kernel per tile
};

// What a kernel sees of the tile it runs on.
struct TileContext {
  Tile tile;
  int worker = 0;  // 0 .. threads-1; stable for a worker thread
};

class TileInputs {
 public:
  // Band b of input port p, over the port's window (padded per EdgePolicy).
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

class TileKernel {
 public:
  virtual ~TileKernel() = default;
  virtual const KernelSpec& spec() const = 0;
  // Computes the outputs of one tile. May throw; the engine then cancels the
  // job and reports the kernel name, tile id and rect.
  virtual void run(const TileContext& ctx, const TileInputs& in, const TileOutputs& out,
                   std::span<std::byte> scratch) const = 0;
};

using KernelFunction = std::function<void(const TileContext&, const TileInputs&, const TileOutputs&,
                                          std::span<std::byte>)>;

// A kernel from a spec and a function.
std::unique_ptr<TileKernel> make_kernel(KernelSpec spec, KernelFunction run);

}  // namespace tessera
