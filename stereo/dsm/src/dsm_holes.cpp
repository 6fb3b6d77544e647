#include "tessera/stereo/dsm_holes.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

#include "tessera/core/error.hpp"
#include "tessera/core/kernel.hpp"

namespace tessera::stereo {

namespace {

struct FillSummary {
  i64 holes = 0, cells = 0;
  void operator+=(const FillSummary& o) { holes += o.holes, cells += o.cells; }
};

struct FillState {
  std::vector<std::int32_t> label;    // per window cell: 0 unvisited, else the hole's number
  std::vector<std::int64_t> queue;    // cells of the hole being flooded (window indices)
  std::vector<std::int64_t> border;   // its valid neighbours
};

}  // namespace

HoleFillSummary fill_small_holes(const RasterSource& heights, RasterSink& out, i64 max_cells,
                                 const StreamOptions& stream_options) {
  if (max_cells < 1 || max_cells > 100000)
    fail_input("hole filling: max_cells = ", max_cells, ": must lie in [1, 100000]");
  const RasterInfo in = heights.info(), oi = out.info();
  if (in.bands != 1 || in.width != oi.width || in.height != oi.height)
    fail_input(heights.describe(), ": hole filling needs one band of the output's size (", oi.width, " x ", oi.height, ")");
  const i64 halo = max_cells + 1;
  Kernel<FillSummary, FillState> kernel{
      .spec = {.name = "dsm_fill_holes",
               .halo = halo,
               .inputs = {{.name = "heights", .edge = EdgePolicy::Nodata}},
               .outputs = {{.name = "filled"}},
               .worker_bytes = 0,
               .min_tile = 16},
      .make_state = [](const WorkerContext&) { return FillState{}; },
      .run = [max_cells](const auto& ctx, const TileInputs& tin, const TileOutputs& tout) {
        FillSummary sum;
        FillState& st = ctx.state;
        const View<const float> src = tin.get<float>(0);
        const View<float> dst = tout.get<float>(0);
        const Rect& win = src.rect();
        const Rect& core = ctx.tile.core;
        for (i64 y = core.y; y < core.bottom(); ++y)
          std::copy_n(src.row(y) + (core.x - win.x), core.width, dst.row(y));
        st.label.assign(static_cast<std::size_t>(win.area()), 0);
        auto index = [&win](i64 x, i64 y) { return (y - win.y) * win.width + (x - win.x); };
        std::int32_t next_label = 0;
        for (i64 y = core.y; y < core.bottom(); ++y)
          for (i64 x = core.x; x < core.right(); ++x) {
            if (!std::isnan(src(x, y)) || st.label[static_cast<std::size_t>(index(x, y))] != 0) continue;
            // Flood the hole over the window; it is small enough only if it
            // stays under max_cells and away from the window's edge.
            const std::int32_t id = ++next_label;
            st.queue.clear();
            st.border.clear();
            st.queue.push_back(index(x, y));
            st.label[static_cast<std::size_t>(index(x, y))] = id;
            bool fillable = true;
            for (std::size_t head = 0; head < st.queue.size(); ++head) {
              const i64 k = st.queue[head], cx = win.x + k % win.width, cy = win.y + k / win.width;
              if (cx == win.x || cy == win.y || cx == win.right() - 1 || cy == win.bottom() - 1) fillable = false;
              const i64 nx[4] = {cx - 1, cx + 1, cx, cx}, ny[4] = {cy, cy, cy - 1, cy + 1};
              for (int n = 0; n < 4; ++n) {
                if (!win.contains(nx[n], ny[n])) continue;
                const i64 nk = index(nx[n], ny[n]);
                std::int32_t& l = st.label[static_cast<std::size_t>(nk)];
                if (!std::isnan(src(nx[n], ny[n]))) {
                  if (l != -id) st.border.push_back(nk), l = -id;  // each border cell once per hole
                  continue;
                }
                if (l != 0) continue;
                l = id;
                st.queue.push_back(nk);
              }
            }
            if (!fillable || static_cast<i64>(st.queue.size()) >= max_cells) continue;
            bool touches_core = false;
            for (const i64 k : st.queue) {
              const i64 cx = win.x + k % win.width, cy = win.y + k / win.width;
              if (!core.contains(cx, cy)) continue;
              touches_core = true;
              double wsum = 0, vsum = 0;
              for (const i64 b : st.border) {
                const i64 bx = win.x + b % win.width, by = win.y + b / win.width;
                const double d2 = double((bx - cx) * (bx - cx) + (by - cy) * (by - cy));
                wsum += 1.0 / d2;
                vsum += src(bx, by) / d2;
              }
              dst(cx, cy) = static_cast<float>(vsum / wsum);
              ++sum.cells;
            }
            // A hole is counted by the tile that holds its first cell in row-major order.
            if (touches_core) {
              i64 first = st.queue.front();
              for (const i64 k : st.queue) first = std::min(first, k);
              const i64 fx = win.x + first % win.width, fy = win.y + first / win.width;
              if (core.contains(fx, fy)) ++sum.holes;
            }
          }
        return sum;
      }};
  kernel.spec.worker_bytes =
      (stream_options.tile_width + 2 * halo) * (stream_options.tile_height + 2 * halo) * static_cast<i64>(3 * sizeof(std::int64_t));
  const auto r = stream(kernel, {&heights}, {&out}, stream_options);
  return {r.summary.holes, r.summary.cells, r.stream};
}

}  // namespace tessera::stereo
