// Bounded memory on a chip far larger than the budget: a 20000 x 20000
// float32 chip (1.6 GB on disk, made here and deleted after) is generated and
// then read back through the engine with a 64 MiB budget. The engine's
// accounted peak stays within the budget, and so does the process's peak
// resident set (VmHWM, which counts the mapped file pages) up to a fixed
// allowance for the test binary itself.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <fstream>
#include <string>
#include <thread>

#include "temp_dir.hpp"
#include "tessera/core/budget.hpp"
#include "tessera/core/chip_file.hpp"
#include "tessera/core/stream.hpp"
#include "tessera/core/units.hpp"

namespace tessera {
namespace {

std::int64_t peak_rss_bytes() {
  std::ifstream status("/proc/self/status");
  std::string key;
  while (status >> key) {
    if (key == "VmHWM:") {
      std::int64_t kib = 0;
      status >> kib;
      return kib * 1024;
    }
    std::getline(status, key);
  }
  return -1;
}

}  // namespace

TEST(MemoryBudget, AccountsAndRefusesOverdraft) {
  MemoryBudget b(100);
  b.reserve(60);
  b.reserve(40);
  EXPECT_EQ(b.peak(), 100);
  EXPECT_THROW(b.reserve(1), InternalError);
  b.release(50);
  EXPECT_EQ(b.in_use(), 50);
  EXPECT_EQ(b.peak(), 100);
  EXPECT_THROW(MemoryBudget(0), InputError);
}

TEST(MemoryBudget, HugeChipStreamsWithinBudget) {
  testing::TempDir dir("budget");
  constexpr i64 side = 20000;
  const std::int64_t budget = 64 * MiB;
  const std::int64_t rss_before = peak_rss_bytes();
  ChipInfo info;
  info.width = info.height = side;
  info.type = PixelType::F32;
  auto chip = ChipFile::create(dir / "huge.chip", info);

  const Kernel<> gen{.spec = {.name = "ramp", .outputs = {{.name = "ramp"}}},
                     .run = [](const auto&, const TileInputs&, const TileOutputs& out) {
                       const View<float> v = out.get<float>(0);
                       for (i64 y = v.y0(); y < v.rect().bottom(); ++y)
                         for (i64 x = v.x0(); x < v.rect().right(); ++x) v(x, y) = static_cast<float>((x + y) % 1024);
                     }};
  StreamOptions opt;
  opt.memory_budget = budget;
  opt.threads = 2;
  // Let the budget, not the default cap, decide how many tiles are in flight.
  opt.max_tiles_in_flight = 1000;
  const StreamSummary written = stream(gen, {}, {chip.get()}, opt);
  EXPECT_LE(written.accounted_peak, budget);

  // Read everything back with a halo, summing per tile. Summaries are
  // combined in tile order, so while the first tile is held back every later
  // tile finishes and waits, holding its memory: the budget, not the default
  // cap, bounds how many tiles are in flight, and the test can tell. The
  // first tile waits until the others stop finishing (the budget is full),
  // not for a fixed time: a slow machine or a sanitizer must not change what
  // the test sees.
  struct Sum {
    std::int64_t total = 0;
    void operator+=(const Sum& o) { total += o.total; }
  };
  std::atomic<int> finished{0};
  const Kernel<Sum> sum{.spec = {.name = "checksum", .halo = 8, .inputs = {{.name = "in"}}},
                        .run = [&finished](const auto& ctx, const TileInputs& in, const TileOutputs&) {
                          if (ctx.tile.id == 0) {
                            int seen = -1;
                            for (int i = 0; i < 100 && (finished.load() != seen || seen <= 0); ++i) {  // at most 25 s
                              seen = finished.load();
                              std::this_thread::sleep_for(std::chrono::milliseconds(250));
                            }
                          }
                          const View<const float> v = in.get<float>(0);
                          Sum s;
                          for (i64 y = ctx.tile.core.y; y < ctx.tile.core.bottom(); ++y)
                            for (i64 x = ctx.tile.core.x; x < ctx.tile.core.right(); ++x)
                              s.total += static_cast<std::int64_t>(v(x, y));
                          ++finished;
                          return s;
                        }};
  const auto read = stream(sum, {chip.get()}, {}, opt);
  EXPECT_LE(read.stream.accounted_peak, budget);
  EXPECT_GT(read.stream.accounted_peak, budget / 2) << "the budget was not used: the test proves nothing";
  EXPECT_EQ(read.stream.tiles, 40 * 40);

  // Expected sum of (x + y) % 1024 over the chip, computed by rows.
  std::int64_t expected = 0;
  for (i64 y = 0; y < side; ++y) {
    const i64 full = side / 1024, rest = side % 1024;
    // Over a full period the values 0..1023 each appear once.
    expected += full * (1023 * 1024 / 2);
    const i64 start = (full * 1024 + y) % 1024;
    for (i64 i = 0; i < rest; ++i) expected += (start + i) % 1024;
  }
  EXPECT_EQ(read.summary.total, expected);

  const std::int64_t rss = peak_rss_bytes();
  ASSERT_GT(rss, 0);
  // The process had rss_before resident at the start (test binary, TBB);
  // the job may add at most the budget plus a 64 MiB allowance for
  // allocator slack and the page tables of the mappings.
#if !defined(__SANITIZE_THREAD__)  // TSan's shadow memory is resident too: several bytes per byte touched
  EXPECT_LE(rss - rss_before, budget + 64 * MiB)
      << "peak RSS " << format_byte_size(rss) << " (before: " << format_byte_size(rss_before) << ")";
#endif
  std::cout << "peak RSS " << format_byte_size(rss) << ", before the job " << format_byte_size(rss_before)
            << "; accounted peaks " << format_byte_size(written.accounted_peak) << " / "
            << format_byte_size(read.stream.accounted_peak) << "\n";
}

}  // namespace tessera
