// stream(): tiled output equals whole-image output bit for bit (box filter
// and Sobel magnitude, several tile sizes, halos and thread counts), edge
// policies, data-dependent windows, ordered accumulation, progress, and
// error propagation.
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <random>

#include "temp_dir.hpp"
#include "tessera/core/chip_file.hpp"
#include "tessera/core/stream.hpp"

namespace tessera {
namespace {

Image<float> random_image(i64 w, i64 h, std::uint64_t seed) {
  Image<float> img(w, h);
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(0.f, 1000.f);
  for (i64 y = 0; y < h; ++y)
    for (i64 x = 0; x < w; ++x) img(x, y) = u(rng);
  return img;
}

i64 clampi(i64 v, i64 lo, i64 hi) { return std::min(std::max(v, lo), hi); }

// The per-pixel arithmetic, shared by the kernel and the whole-image
// reference so that both sum in the same order.
template <class Get>
float box_at(Get get, i64 x, i64 y, int r) {
  float s = 0;
  for (i64 dy = -r; dy <= r; ++dy)
    for (i64 dx = -r; dx <= r; ++dx) s += get(x + dx, y + dy);
  return s / float((2 * r + 1) * (2 * r + 1));
}

template <class Get>
float sobel_at(Get get, i64 x, i64 y) {
  const float gx = (get(x + 1, y - 1) + 2 * get(x + 1, y) + get(x + 1, y + 1)) -
                   (get(x - 1, y - 1) + 2 * get(x - 1, y) + get(x - 1, y + 1));
  const float gy = (get(x - 1, y + 1) + 2 * get(x, y + 1) + get(x + 1, y + 1)) -
                   (get(x - 1, y - 1) + 2 * get(x, y - 1) + get(x + 1, y - 1));
  return std::sqrt(gx * gx + gy * gy);
}

Image<float> whole_image(const Image<float>& in, bool sobel) {
  Image<float> out(in.rect());
  auto get = [&](i64 x, i64 y) { return in(clampi(x, 0, in.width() - 1), clampi(y, 0, in.height() - 1)); };
  for (i64 y = 0; y < in.height(); ++y)
    for (i64 x = 0; x < in.width(); ++x) out(x, y) = sobel ? sobel_at(get, x, y) : box_at(get, x, y, 3);
  return out;
}

Kernel<> filter_kernel(bool sobel, i64 halo) {
  return Kernel<>{
      .spec = {.name = sobel ? "sobel" : "box7",
               .halo = halo,
               .inputs = {{.name = "image"}},
               .outputs = {{.name = "filtered"}}},
      .run = [sobel](const auto& ctx, const TileInputs& in, const TileOutputs& out) {
        const View<const float> src = in.get<float>(0);
        const View<float> dst = out.get<float>(0);
        auto get = [&](i64 x, i64 y) { return src(x, y); };
        for (i64 y = ctx.tile.core.y; y < ctx.tile.core.bottom(); ++y)
          for (i64 x = ctx.tile.core.x; x < ctx.tile.core.right(); ++x)
            dst(x, y) = sobel ? sobel_at(get, x, y) : box_at(get, x, y, 3);
      }};
}

struct Case {
  bool sobel;
  i64 tile;
  i64 extra_halo;
  int threads;
};

class TileInvariance : public ::testing::TestWithParam<Case> {};

TEST_P(TileInvariance, TiledEqualsWholeImage) {
  const Case c = GetParam();
  const Image<float> input = random_image(613, 421, 42);
  const Image<float> expected = whole_image(input, c.sobel);
  std::vector<Image<float>> bands;
  bands.push_back(input.clone());
  ImageRaster<float> src(std::move(bands));
  ImageRaster<float> dst(613, 421, 1, -1.f);
  auto kernel = filter_kernel(c.sobel, (c.sobel ? 1 : 3) + c.extra_halo);
  StreamOptions opt;
  opt.tile_width = opt.tile_height = c.tile;
  opt.threads = c.threads;
  const StreamSummary s = stream(kernel, {&src}, {&dst}, opt);
  EXPECT_EQ(s.tiles, ((613 + c.tile - 1) / c.tile) * ((421 + c.tile - 1) / c.tile));
  EXPECT_LE(s.accounted_peak, s.budget);
  for (i64 y = 0; y < 421; ++y)
    for (i64 x = 0; x < 613; ++x)
      ASSERT_EQ(dst.band(0)(x, y), expected(x, y)) << "pixel " << x << "," << y;  // bit-identical
}

INSTANTIATE_TEST_SUITE_P(Kernels, TileInvariance,
                         ::testing::Values(Case{false, 37, 0, 1}, Case{false, 37, 0, 2}, Case{false, 64, 5, 2},
                                           Case{false, 500, 0, 2}, Case{false, 500, 20, 1}, Case{true, 37, 0, 2},
                                           Case{true, 64, 3, 1}, Case{true, 500, 0, 2}, Case{true, 64, 0, 2}));

TEST(Stream, ChipFilesWithTypeConversion) {
  testing::TempDir dir("stream");
  ChipInfo in_info;
  in_info.width = 700;
  in_info.height = 300;
  in_info.type = PixelType::U16;
  in_info.block_width = 128;
  in_info.block_height = 64;
  auto in = ChipFile::create(dir / "in.chip", in_info);
  Image<std::uint16_t> pixels(700, 300);
  Image<float> as_float(700, 300);
  for (i64 y = 0; y < 300; ++y)
    for (i64 x = 0; x < 700; ++x) as_float(x, y) = pixels(x, y) = static_cast<std::uint16_t>((x * 31 + y * 17) % 2048);
  in->write<std::uint16_t>(0, pixels.cview());
  in->commit();
  auto reopened = ChipFile::open(dir / "in.chip");
  ChipInfo out_info = in_info;
  out_info.type = PixelType::F32;
  auto out = ChipFile::create(dir / "out.chip", out_info);
  auto kernel = filter_kernel(false, 3);
  StreamOptions opt;
  opt.tile_width = opt.tile_height = 100;
  stream(kernel, {reopened.get()}, {out.get()}, opt);
  out->commit();
  const Image<float> expected = whole_image(as_float, false);
  const Image<float> got = ChipFile::open(dir / "out.chip")->read_image<float>(0, Rect{0, 0, 700, 300});
  for (i64 y = 0; y < 300; ++y)
    for (i64 x = 0; x < 700; ++x) ASSERT_EQ(got(x, y), expected(x, y)) << x << "," << y;
}

TEST(Stream, EdgePolicies) {
  ImageRaster<float> src(10, 10, 1, 5.f);
  for (auto policy : {EdgePolicy::Constant, EdgePolicy::Nodata, EdgePolicy::Replicate}) {
    struct Checked {
      int tiles = 0;
      void operator+=(const Checked& o) { tiles += o.tiles; }
    };
    const Kernel<Checked> k{
        .spec = {.name = "edges", .halo = 2, .inputs = {{.name = "in", .edge = policy, .constant = -3}}},
        .run = [policy](const auto&, const TileInputs& in, const TileOutputs&) {
          const View<const float> v = in.get<float>(0);
          EXPECT_EQ(v.rect().width, 14);
          const float corner = v(-2, -2), inside = v(0, 0);
          EXPECT_EQ(inside, 5.f);
          if (policy == EdgePolicy::Constant) {
            EXPECT_EQ(corner, -3.f);
          } else if (policy == EdgePolicy::Nodata) {
            EXPECT_TRUE(std::isnan(corner));
          } else {
            EXPECT_EQ(corner, 5.f);
          }
          return Checked{1};
        }};
    StreamOptions opt;
    opt.tile_width = opt.tile_height = 10;
    EXPECT_EQ(stream(k, {&src}, {}, opt).summary.tiles, 1);
  }
}

TEST(Stream, PlannedWindowOffTheRaster) {
  // A window entirely right of the raster replicates the last column.
  ImageRaster<float> src(20, 20, 1);
  for (i64 y = 0; y < 20; ++y)
    for (i64 x = 0; x < 20; ++x) src.band(0)(x, y) = float(x + 100 * y);
  const Kernel<> k{
      .spec = {.name = "shifted",
               .inputs = {{.name = "in", .type = PixelType::F64, .window = Window::Planned}},
               .outputs = {{.name = "out"}}},
      .plan = [](const PlanContext& p) { return TilePlan{.windows = {p.tile.core.translated(50, 0)}}; },
      .run = [](const auto& ctx, const TileInputs& in, const TileOutputs& out) {
        const View<const double> v = in.get<double>(0);
        for (i64 y = ctx.tile.core.y; y < ctx.tile.core.bottom(); ++y)
          for (i64 x = ctx.tile.core.x; x < ctx.tile.core.right(); ++x)
            out.get<float>(0)(x, y) = static_cast<float>(v(x + 50, y));
      }};
  ImageRaster<float> dst(20, 20, 1);
  StreamOptions opt;
  opt.tile_width = opt.tile_height = 8;
  stream(k, {&src}, {&dst}, opt);
  for (i64 y = 0; y < 20; ++y) EXPECT_EQ(dst.band(0)(3, y), float(19 + 100 * y));
}

// Accumulation: every tile adds values over its padded footprint. Sums are
// formed in tile-id order, so they are identical for any thread count.
Image<double> accumulate_with(int threads) {
  const Kernel<> k{
      .spec = {.name = "splat",
               .halo = 7,
               .outputs = {{.name = "sum", .type = PixelType::F64, .bands = 2, .accumulate = true}}},
      .run = [](const auto& ctx, const TileInputs&, const TileOutputs& out) {
        const View<double> v = out.get<double>(0, 0), w = out.get<double>(0, 1);
        for (i64 y = v.y0(); y < v.rect().bottom(); ++y)
          for (i64 x = v.x0(); x < v.rect().right(); ++x) {
            v(x, y) = 0.1 * double(x) + 0.37 * double(ctx.tile.id) + 1e-9 * double(y);
            w(x, y) = 1.0;
          }
      }};
  ImageRaster<double> dst(97, 61, 2, 0.0);
  StreamOptions opt;
  opt.tile_width = 16;
  opt.tile_height = 12;
  opt.threads = threads;
  stream(k, {}, {&dst}, opt);
  Image<double> result = dst.band(0).clone();
  // The weight band counts the tiles whose padded rect holds the pixel.
  const TileGrid grid(Rect{0, 0, 97, 61}, 16, 12, 7);
  for (i64 y = 0; y < 61; y += 5)
    for (i64 x = 0; x < 97; x += 5) {
      int count = 0;
      for (i64 id = 0; id < grid.size(); ++id) count += grid.tile(id).read.contains(x, y);
      EXPECT_EQ(dst.band(1)(x, y), double(count)) << x << "," << y;
    }
  return result;
}

TEST(Stream, AccumulationIsOrderedAndThreadIndependent) {
  const Image<double> one = accumulate_with(1), two = accumulate_with(2);
  for (i64 y = 0; y < 61; ++y)
    for (i64 x = 0; x < 97; ++x) ASSERT_EQ(one(x, y), two(x, y));
}

TEST(Stream, ProgressReachesTotal) {
  ImageRaster<float> src(100, 100, 1), dst(100, 100, 1);
  auto k = filter_kernel(false, 3);
  StreamOptions opt;
  opt.tile_width = opt.tile_height = 30;
  i64 last = 0, calls = 0;
  opt.progress = [&](i64 done, i64 total) {
    EXPECT_EQ(total, 16);
    EXPECT_EQ(done, last + 1);
    last = done;
    ++calls;
  };
  stream(k, {&src}, {&dst}, opt);
  EXPECT_EQ(calls, 16);
}

TEST(Stream, FirstErrorCancelsAndNamesTheTile) {
  testing::TempDir dir("stream");
  ImageRaster<float> src(400, 400, 1);
  ChipInfo info;
  info.width = info.height = 400;
  std::atomic<int> runs{0};
  {
    auto out = ChipFile::create(dir / "out.chip", info);
    const Kernel<> k{.spec = {.name = "fragile", .inputs = {{.name = "in"}}, .outputs = {{.name = "out"}}},
                     .run = [&](const auto& ctx, const TileInputs&, const TileOutputs&) {
                       ++runs;
                       if (ctx.tile.id == 5) throw std::runtime_error("bad pixel");
                     }};
    StreamOptions opt;
    opt.tile_width = opt.tile_height = 50;
    try {
      stream(k, {&src}, {out.get()}, opt);
      FAIL() << "no error";
    } catch (const KernelError& e) {
      EXPECT_EQ(e.kernel(), "fragile");
      EXPECT_EQ(e.tile_id(), 5);
      EXPECT_EQ(e.rect(), (Rect{250, 0, 50, 50}));
      EXPECT_NE(std::string(e.what()).find("bad pixel"), std::string::npos);
    }
    EXPECT_LT(runs.load(), 64) << "the graph was not cancelled";
  }
  EXPECT_TRUE(std::filesystem::is_empty(dir.path())) << "a failed job left a file";
}

TEST(Stream, BudgetBelowOneTileFailsBeforeWork) {
  ImageRaster<float> src(1000, 1000, 1), dst(1000, 1000, 1);
  std::atomic<int> runs{0};
  const Kernel<> k{
      .spec = {.name = "greedy", .halo = 2, .inputs = {{.name = "in"}}, .outputs = {{.name = "out"}}},
      .run = [&](const auto&, const TileInputs&, const TileOutputs&) { ++runs; }};
  StreamOptions opt;
  opt.memory_budget = 1 << 20;  // a 500 x 500 f32 tile needs ~2 MB in and out
  try {
    stream(k, {&src}, {&dst}, opt);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("cannot hold one tile"), std::string::npos) << e.what();
  }
  EXPECT_EQ(runs.load(), 0);
}

TEST(Stream, PortMismatchIsAnInputError) {
  ImageRaster<float> src(10, 10, 1), dst(12, 10, 1);
  auto k = filter_kernel(false, 3);
  EXPECT_THROW(stream(k, {&src}, {}, StreamOptions{}), InputError);
  ImageRaster<float> dst2(10, 10, 1);
  ImageRaster<float> other(10, 12, 1);
  // Output size differing from the first output's extent.
  const Kernel<> k2{.spec = {.name = "two", .outputs = {{.name = "a"}, {.name = "b"}}},
                    .run = [](const auto&, const TileInputs&, const TileOutputs&) {}};
  EXPECT_THROW(stream(k2, {}, {&dst2, &other}, StreamOptions{}), InputError);
}

}  // namespace
}  // namespace tessera
