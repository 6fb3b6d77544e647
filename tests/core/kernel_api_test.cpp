// The engine's kernel API: plan steps with data-dependent windows read
// inside the budget, per-worker state made once per worker, per-tile
// summaries combined in tile-id order, error types kept across the graph,
// fitting a job to its budget, and the footprint check.
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <mutex>
#include <set>

#include "tessera/core/stream.hpp"
#include "tessera/core/units.hpp"

namespace tessera {
namespace {

ImageRaster<float> ramp(i64 w, i64 h) {
  ImageRaster<float> r(w, h, 1);
  for (i64 y = 0; y < h; ++y)
    for (i64 x = 0; x < w; ++x) r.band(0)(x, y) = float(x + 1000 * y);
  return r;
}

// A plan that reads its tile of `offsets` (one value per pixel, a shift in
// x) and asks for the source window those shifts reach: the pattern of a
// remap, where the window depends on data only the tile has.
TEST(KernelApi, PlanReadsItsPortsAndChoosesWindows) {
  const i64 w = 90, h = 40;
  const ImageRaster<float> source = ramp(w, h);
  ImageRaster<float> offsets(w, h, 1);
  for (i64 y = 0; y < h; ++y)
    for (i64 x = 0; x < w; ++x) offsets.band(0)(x, y) = float((x / 30) * 7 - 5);  // -5, 2, 9 by column band
  struct Plan : TilePlan {
    i64 min_shift = 0, max_shift = 0;
  };
  struct Windows {
    std::vector<Rect> seen;
    void operator+=(const Windows& o) { seen.insert(seen.end(), o.seen.begin(), o.seen.end()); }
  };
  const Kernel<Windows, NoState, Plan> k{
      .spec = {.name = "shift",
               .inputs = {{.name = "offsets", .in_plan = true},
                          {.name = "source", .edge = EdgePolicy::Nodata, .window = Window::Planned}},
               .outputs = {{.name = "shifted"}}},
      .plan =
          [](const PlanContext& p) {
            const View<const float> off = p.in.get<float>(0);
            EXPECT_EQ(off.rect(), p.tile.core);
            EXPECT_EQ(p.in.ports_[1].size(), 1u);
            EXPECT_TRUE(p.in.view(1).rect.empty()) << "a port not read for the plan has an empty view";
            float lo = INFINITY, hi = -INFINITY;
            for (i64 y = off.y0(); y < off.rect().bottom(); ++y)
              for (i64 x = off.x0(); x < off.rect().right(); ++x) lo = std::min(lo, off(x, y)), hi = std::max(hi, off(x, y));
            Plan plan;
            plan.min_shift = static_cast<i64>(lo);
            plan.max_shift = static_cast<i64>(hi);
            const Rect c = p.tile.core;
            plan.windows = {Rect{}, c.expanded(-plan.min_shift, 0, plan.max_shift, 0)};
            return plan;
          },
      .run =
          [](const auto& ctx, const TileInputs& in, const TileOutputs& out) {
            const View<const float> off = in.get<float>(0), src = in.get<float>(1);
            const View<float> dst = out.get<float>(0);
            EXPECT_EQ(src.rect(), ctx.plan.windows[1]);
            for (i64 y = ctx.tile.core.y; y < ctx.tile.core.bottom(); ++y)
              for (i64 x = ctx.tile.core.x; x < ctx.tile.core.right(); ++x)
                dst(x, y) = src.at(x + static_cast<i64>(off(x, y)), y);
            return Windows{{src.rect()}};
          }};
  for (int threads : {1, 2}) {
    ImageRaster<float> dst(w, h, 1);
    StreamOptions opt;
    opt.tile_width = 25;
    opt.tile_height = 20;
    opt.threads = threads;
    const auto r = stream(k, {&offsets, &source}, {&dst}, opt);
    EXPECT_GT(r.stream.plan_bytes, 0);
    ASSERT_EQ(r.summary.seen.size(), 8u);
    // Tile 1 (x 25..49) holds shifts -5 and 2.
    EXPECT_EQ(r.summary.seen[1], (Rect{20, 0, 32, 20}));
    for (i64 y = 0; y < h; ++y)
      for (i64 x = 0; x < w; ++x) {
        const i64 sx = x + static_cast<i64>(offsets.band(0)(x, y));
        const float expected = sx >= 0 && sx < w ? source.band(0)(sx, y) : NAN;
        if (std::isnan(expected)) EXPECT_TRUE(std::isnan(dst.band(0)(x, y))) << x << "," << y;
        else EXPECT_EQ(dst.band(0)(x, y), expected) << x << "," << y;
      }
  }
}

TEST(KernelApi, EmptyPlannedWindowGivesAnEmptyView) {
  const ImageRaster<float> source = ramp(10, 10);
  const Kernel<> k{.spec = {.name = "nothing", .inputs = {{.name = "in", .window = Window::Planned}}},
                   .plan = [](const PlanContext&) { return TilePlan{.windows = {Rect{}}}; },
                   .run = [](const auto&, const TileInputs& in, const TileOutputs&) {
                     EXPECT_TRUE(in.get<float>(0).empty());
                   }};
  EXPECT_EQ(stream(k, {&source}, {}, StreamOptions{}).tiles, 1);
}

// Summaries are combined in tile-id order whatever the thread count: the
// ids arrive sorted, and a floating-point sum (order-dependent) is the same.
TEST(KernelApi, SummariesCombineInTileOrder) {
  struct Order {
    std::vector<i64> ids;
    double sum = 0;
    void operator+=(const Order& o) {
      ids.insert(ids.end(), o.ids.begin(), o.ids.end());
      sum += o.sum;
    }
  };
  const Kernel<Order> k{.spec = {.name = "order"},
                        .run = [](const auto& ctx, const TileInputs&, const TileOutputs&) {
                          return Order{{ctx.tile.id}, 0.1 * double(ctx.tile.id) + 1e-7 * double(ctx.tile.id % 7)};
                        }};
  std::vector<double> sums;
  for (int threads : {1, 2}) {
    StreamOptions opt;
    opt.extent = Rect{0, 0, 1000, 1000};
    opt.tile_width = opt.tile_height = 37;
    opt.threads = threads;
    const auto r = stream(k, {}, {}, opt);
    ASSERT_EQ(static_cast<i64>(r.summary.ids.size()), r.stream.tiles);
    for (std::size_t i = 0; i < r.summary.ids.size(); ++i) ASSERT_EQ(r.summary.ids[i], static_cast<i64>(i));
    sums.push_back(r.summary.sum);
  }
  EXPECT_EQ(sums[0], sums[1]);
}

// make_state runs once per worker that takes a tile, sees the largest
// worker_bytes any tile asked for, and its state is destroyed when stream()
// returns; the declared bytes are in the accounted peak.
TEST(KernelApi, WorkerStateIsMadeOncePerWorkerAndReleased) {
  struct Counters {
    std::atomic<int> made{0}, destroyed{0};
    std::mutex mutex;
    std::set<int> workers;
  };
  auto counters = std::make_shared<Counters>();
  struct State {
    std::shared_ptr<Counters> c;
    std::vector<float> scratch;
    int uses = 0;
    State(std::shared_ptr<Counters> cc, i64 bytes) : c(std::move(cc)), scratch(static_cast<std::size_t>(bytes / 4)) {
      ++c->made;
    }
    State(State&& o) noexcept : c(std::move(o.c)), scratch(std::move(o.scratch)), uses(o.uses) {}
    ~State() {
      if (c) ++c->destroyed;
    }
  };
  struct Uses {
    i64 tiles = 0;
    void operator+=(const Uses& o) { tiles += o.tiles; }
  };
  const Kernel<Uses, State> k{
      .spec = {.name = "stateful", .worker_bytes = 1 << 20},
      .plan = [](const PlanContext& p) { return TilePlan{.worker_bytes = p.tile.id == 3 ? 3 << 20 : 0}; },
      .make_state =
          [counters](const WorkerContext& w) {
            EXPECT_EQ(w.worker_bytes, 3 << 20);
            std::lock_guard lock(counters->mutex);
            EXPECT_TRUE(counters->workers.insert(w.worker).second) << "a second state for worker " << w.worker;
            return State(counters, w.worker_bytes);
          },
      .run =
          [](const auto& ctx, const TileInputs&, const TileOutputs&) {
            EXPECT_EQ(static_cast<i64>(ctx.state.scratch.size()) * 4, 3 << 20);
            ++ctx.state.uses;
            return Uses{1};
          }};
  StreamOptions opt;
  opt.extent = Rect{0, 0, 400, 400};
  opt.tile_width = opt.tile_height = 50;
  opt.threads = 2;
  const auto r = stream(k, {}, {}, opt);
  EXPECT_EQ(r.summary.tiles, 64);
  EXPECT_EQ(r.stream.worker_bytes, 3 << 20);
  EXPECT_GE(counters->made.load(), 1);
  EXPECT_LE(counters->made.load(), 2);
  EXPECT_EQ(counters->destroyed.load(), counters->made.load()) << "states outlived stream()";
  EXPECT_GE(r.stream.accounted_peak, static_cast<i64>(counters->made.load()) * (3 << 20));
}

// An InputError thrown inside a kernel (or its plan) reaches the caller as an
// InputError, with the site attached; a foreign exception arrives as a
// KernelError, an InternalError.
TEST(KernelApi, ErrorsKeepTheirTypeAndGainTheSite) {
  StreamOptions opt;
  opt.extent = Rect{0, 0, 300, 300};
  opt.tile_width = opt.tile_height = 100;
  const Kernel<> bad_input{.spec = {.name = "reader"},
                           .run = [](const auto& ctx, const TileInputs&, const TileOutputs&) {
                             if (ctx.tile.id == 4) fail_input("corrupt block in input.tif");
                           }};
  try {
    stream(bad_input, {}, {}, opt);
    FAIL() << "no error";
  } catch (const InputError& e) {
    ASSERT_TRUE(e.site().has_value());
    EXPECT_EQ(e.site()->kernel, "reader");
    EXPECT_EQ(e.site()->tile_id, 4);
    EXPECT_EQ(e.site()->rect, (Rect{100, 100, 100, 100}));
    EXPECT_EQ(e.message(), "corrupt block in input.tif");
    EXPECT_NE(std::string(e.what()).find("kernel 'reader' failed on tile 4"), std::string::npos) << e.what();
  }
  const Kernel<> bad_plan{.spec = {.name = "planner"},
                          .plan =
                              [](const PlanContext& p) {
                                if (p.tile.id == 2) fail_input("no DEM under the tile");
                                return TilePlan{};
                              },
                          .run = [](const auto&, const TileInputs&, const TileOutputs&) {}};
  try {
    stream(bad_plan, {}, {}, opt);
    FAIL() << "no error";
  } catch (const InputError& e) {
    ASSERT_TRUE(e.site().has_value());
    EXPECT_EQ(e.site()->tile_id, 2);
    EXPECT_EQ(e.site()->stage, "planning");
  }
  const Kernel<> foreign{.spec = {.name = "foreign"},
                         .run = [](const auto&, const TileInputs&, const TileOutputs&) { throw std::bad_alloc(); }};
  EXPECT_THROW(stream(foreign, {}, {}, opt), InternalError);
}

// When the state of every worker and a tile do not fit, the engine runs
// fewer workers; when one worker does not fit either, smaller tiles (if the
// kernel allows); it says what it chose, and fails only when a minimal tile
// does not fit.
TEST(KernelApi, FitsTheJobToTheBudget) {
  ImageRaster<float> src(2000, 2000, 1), dst(2000, 2000, 1);
  auto copy = [](i64 min_tile, i64 worker_bytes) {
    return Kernel<>{.spec = {.name = "copy",
                             .inputs = {{.name = "in"}},
                             .outputs = {{.name = "out"}},
                             .worker_bytes = worker_bytes,
                             .min_tile = min_tile},
                    .run = [](const auto& ctx, const TileInputs& in, const TileOutputs& out) {
                      copy_pixels(in.get<float>(0), out.get<float>(0));
                    }};
  };
  StreamOptions opt;
  opt.threads = 2;
  opt.tile_width = opt.tile_height = 500;  // 1 MB in + 1 MB out: an arena of 2 MiB
  // 2 workers with 6 MiB of state each do not fit 12 MiB beside a tile; 1 does.
  opt.memory_budget = 12 * MiB;
  StreamSummary s = stream(copy(0, 6 * MiB), {&src}, {&dst}, opt);
  EXPECT_EQ(s.threads, 1);
  EXPECT_EQ(s.tile_width, 500);
  EXPECT_NE(s.fit.find("1 of 2 workers"), std::string::npos) << s.fit;
  EXPECT_LE(s.accounted_peak, s.budget);
  // 1 MiB: a 500 x 500 tile (2 MiB) does not fit; 250 x 250 tiles (0.5 MB) do.
  opt.memory_budget = 1 * MiB;
  s = stream(copy(100, 0), {&src}, {&dst}, opt);
  EXPECT_EQ(s.tile_width, 250);
  EXPECT_EQ(s.threads, 2);
  EXPECT_NE(s.fit.find("using tiles of 250x250"), std::string::npos) << s.fit;
  for (i64 y = 0; y < 2000; y += 97)
    for (i64 x = 0; x < 2000; x += 89) ASSERT_EQ(dst.band(0)(x, y), src.band(0)(x, y));
  // A fixed tile size (min_tile 0) that does not fit is an error naming the need.
  try {
    stream(copy(0, 0), {&src}, {&dst}, opt);
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("cannot hold one tile"), std::string::npos) << e.what();
  }
  // Below the floor: an error too.
  opt.memory_budget = 64 * KiB;
  EXPECT_THROW(stream(copy(100, 0), {&src}, {&dst}, opt), InputError);
}

// The footprint check: guard bytes around every tile buffer catch a kernel
// writing outside its output (through a raw row pointer, which no view
// check can see), naming the kernel, the tile and the buffer.
TEST(KernelApi, FootprintCheckCatchesWritesOutsideTheViews) {
  ImageRaster<float> src(64, 64, 1), dst(64, 64, 1);
  const Kernel<> k{.spec = {.name = "sloppy", .inputs = {{.name = "in"}}, .outputs = {{.name = "out"}}},
                   .run = [](const auto& ctx, const TileInputs&, const TileOutputs& out) {
                     if (ctx.tile.id == 1) out.get<float>(0).row(ctx.tile.core.y)[-1] = 1.0f;
                   }};
  StreamOptions opt;
  opt.tile_width = opt.tile_height = 32;
  opt.check_footprint = true;
  try {
    stream(k, {&src}, {&dst}, opt);
    FAIL() << "no error";
  } catch (const InternalError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("kernel 'sloppy' failed on tile 1"), std::string::npos) << what;
    EXPECT_NE(what.find("output 'out'"), std::string::npos) << what;
  }
  opt.check_footprint = false;
  // Without the check the write lands, unnoticed, in the input buffer before it.
  EXPECT_NO_THROW(stream(k, {&src}, {&dst}, opt));
}

#ifndef NDEBUG
// Debug builds also check every view access: a read outside the declared
// halo fails with the kernel and tile instead of reading a neighbour's bytes.
TEST(KernelApi, DebugBuildsCatchReadsOutsideTheWindow) {
  ImageRaster<float> src(64, 64, 1), dst(64, 64, 1);
  const Kernel<> k{.spec = {.name = "peeker", .halo = 1, .inputs = {{.name = "in"}}, .outputs = {{.name = "out"}}},
                   .run = [](const auto& ctx, const TileInputs& in, const TileOutputs& out) {
                     const View<const float> v = in.get<float>(0);
                     out.get<float>(0)(ctx.tile.core.x, ctx.tile.core.y) = v(ctx.tile.core.x - 2, ctx.tile.core.y);
                   }};
  StreamOptions opt;
  opt.tile_width = opt.tile_height = 32;
  try {
    stream(k, {&src}, {&dst}, opt);
    FAIL() << "no error";
  } catch (const InternalError& e) {
    EXPECT_NE(std::string(e.what()).find("kernel 'peeker' failed on tile"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("outside view"), std::string::npos) << e.what();
  }
}
#endif

}  // namespace
}  // namespace tessera
