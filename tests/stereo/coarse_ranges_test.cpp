// Disparity ranges measured by a coarse matching pass (coarse_ranges.hpp):
//  * a pair with sloping ground and a tall block whose disparity lies far
//    above the ground's: ranges from sparse ground matches (what SIFT gives
//    when the roof has no keypoint) cut the block off, so the fine pass
//    gets it wrong; the coarse ranges hold every true disparity of the pair
//    in its cell's range, the fine pass then finds the block, and the
//    ground's tiles stay far narrower than the search range;
//  * the fallback rules: cells with too few coarse disparities take their
//    measured neighbours' and the caller's ranges, else the nearest measured
//    cell's, else [dmin, dmax]; cells without image the nearest measured
//    cell's;
//  * plan_match_ranges(): the plan's sources as read_plan_disparity_ranges()
//    gives them, and the coarse one searching the plan's RPC envelope;
//  * bad options and inputs are InputErrors naming the option.
// Synthetic data only; each test runs in about a second.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>

#include "input_error.hpp"
#include "tessera/stereo/coarse_ranges.hpp"
#include "tessera/stereo/rectify.hpp"

namespace tessera::stereo {
namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

// Texture at the scales both passes see: bilinear value noise on a 6-pixel
// lattice plus fine noise.
Image<float> texture(i64 w, i64 h, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0, 1);
  const i64 step = 6, gw = w / step + 2, gh = h / step + 2;
  std::vector<float> lattice(static_cast<std::size_t>(gw * gh));
  for (float& v : lattice) v = u(rng);
  Image<float> out(w, h);
  for (i64 y = 0; y < h; ++y)
    for (i64 x = 0; x < w; ++x) {
      const i64 i = x / step, j = y / step;
      const float fx = float(x % step) / step, fy = float(y % step) / step;
      auto at = [&](i64 a, i64 b) { return lattice[static_cast<std::size_t>(b * gw + a)]; };
      const float v = (1 - fy) * ((1 - fx) * at(i, j) + fx * at(i + 1, j)) + fy * ((1 - fx) * at(i, j + 1) + fx * at(i + 1, j + 1));
      out(x, y) = 200.0f * v + 55.0f * u(rng);
    }
  return out;
}

std::unique_ptr<ImageRaster<float>> raster_of(const Image<float>& im) {
  std::vector<Image<float>> b;
  b.push_back(im.clone());
  return std::make_unique<ImageRaster<float>>(std::move(b));
}

MatcherOptions matcher(int dmin, int dmax) {
  MatcherOptions o;
  o.dmin = dmin;
  o.dmax = dmax;
  o.sgm.intensity_min = 0;
  o.sgm.intensity_max = 255;
  return o;
}

StreamOptions stream_options() {
  StreamOptions so;
  so.tile_width = so.tile_height = 160;
  so.threads = 2;
  so.memory_budget = 256LL << 20;
  return so;
}

struct ScratchDir {
  std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("tessera_coarse_ranges_" + std::to_string(::getpid()));
  ScratchDir() { std::filesystem::create_directories(dir); }
  ~ScratchDir() { std::filesystem::remove_all(dir); }
};

// Ground: D = 12 + x / 60 (12..19); a block of 64 x 64 pixels at D = 72
// (a tall building for this baseline). The right view is the left warped by
// D, the nearer (larger D) surface winning; what nothing maps to shows an
// unrelated texture.
class TallBlock : public ::testing::Test {
 protected:
  static constexpr i64 kW = 480, kH = 320;
  static constexpr i64 kBx = 280, kBy = 128, kBs = 64;
  static constexpr int kBlockD = 72;
  static int true_d(i64 x, i64 y) {
    return x >= kBx && x < kBx + kBs && y >= kBy && y < kBy + kBs ? kBlockD : int(12 + x / 60);
  }

  void SetUp() override {
    const Image<float> l = texture(kW, kH, 5), other = texture(kW, kH, 6);
    Image<float> r(kW, kH);
    Image<int> owner_d(kW, kH);
    for (i64 y = 0; y < kH; ++y)
      for (i64 x = 0; x < kW; ++x) r(x, y) = other(x, y), owner_d(x, y) = -1;
    for (i64 y = 0; y < kH; ++y)
      for (i64 x = 0; x < kW; ++x) {
        const int d = true_d(x, y);
        const i64 q = x + d;
        if (q < kW && d > owner_d(q, y)) r(q, y) = l(x, y), owner_d(q, y) = d;
      }
    // A left pixel has a true match when it is the surface its right pixel shows.
    truth = Image<int>(kW, kH);
    for (i64 y = 0; y < kH; ++y)
      for (i64 x = 0; x < kW; ++x) {
        const int d = true_d(x, y);
        truth(x, y) = x + d < kW && owner_d(x + d, y) == d ? d : -1;
      }
    left = raster_of(l);
    right = raster_of(r);
  }

  // What sparse ground matches give: [10, 22] everywhere (SIFT found no
  // keypoint on the roof).
  static DisparityRangeGrid ground_matches() {
    DisparityRangeGrid g(kW, kH, 50);
    for (i64 r = 0; r < g.rows(); ++r)
      for (i64 c = 0; c < g.cols(); ++c) g.set(c, r, DisparityRange{10, 22});
    return g;
  }

  Image<float> run(const MatcherOptions& o, MatchSummary* s) const {
    ImageRaster<float> disp(kW, kH, 1);
    *s = match_rasters(*left, *right, disp, nullptr, o, stream_options());
    return disp.band(0).clone();
  }

  // Fraction of the block's pixels with a true match found within 1 px.
  double block_found(const Image<float>& d) const {
    i64 n = 0, ok = 0;
    for (i64 y = kBy; y < kBy + kBs; ++y)
      for (i64 x = kBx; x < kBx + kBs; ++x) {
        if (truth(x, y) < 0) continue;
        ++n;
        ok += std::isfinite(d(x, y)) && std::abs(d(x, y) - float(truth(x, y))) <= 1.0f;
      }
    return n ? double(ok) / double(n) : 0.0;
  }

  std::unique_ptr<ImageRaster<float>> left, right;
  Image<int> truth;
  ScratchDir scratch;
};

TEST_F(TallBlock, CoarseRangesHoldWhatSparseMatchesMiss) {
  MatcherOptions o = matcher(-20, 120);  // the scene's whole height range
  o.ranges = ground_matches();
  MatchSummary cut;
  const double found_cut = block_found(run(o, &cut));
  EXPECT_LT(found_cut, 0.05) << "the control: the matches' ranges cut the block off";

  CoarseRangeSummary cs;
  const DisparityRangeGrid g =
      coarse_disparity_ranges(*left, *right, o, CoarseRangeOptions{}, stream_options(), scratch.dir / "d.tif", &cs);
  EXPECT_EQ(cs.cells, g.cols() * g.rows());
  EXPECT_EQ(cs.measured + cs.fallback + cs.no_image, cs.cells);
  EXPECT_GE(cs.measured, cs.cells * 9 / 10) << cs.brief();
  EXPECT_EQ(cs.no_image, 0);
  EXPECT_EQ(cs.searched, (DisparityRange{-24, 124}));
  // Every true disparity lies inside its own cell's range.
  i64 outside = 0, checked = 0;
  for (i64 y = 0; y < kH; ++y)
    for (i64 x = 0; x < kW; ++x) {
      if (truth(x, y) < 0) continue;
      ++checked;
      const DisparityRange r = g.at(x / g.cell(), y / g.cell());
      outside += truth(x, y) < r.min || truth(x, y) > r.max;
    }
  EXPECT_GT(checked, kW * kH * 8 / 10);
  EXPECT_EQ(outside, 0);
  // Cells on the ground away from the block are narrow: the ground's 1-2
  // disparities plus the margins (4 + the coarse pass's rounding).
  for (const auto& [c, r] : {std::pair<i64, i64>{0, 0}, {1, 4}, {6, 0}, {2, 3}}) {
    EXPECT_LE(g.at(c, r).width(), 16) << c << ", " << r << ": [" << g.at(c, r).min << ", " << g.at(c, r).max << "]";
  }
  EXPECT_GE(g.at(kBx / 64, kBy / 64).max, kBlockD);  // cell (4, 2) holds part of the block

  MatcherOptions fine = o;
  fine.ranges = g;
  MatchSummary s;
  const Image<float> d = run(fine, &s);
  EXPECT_GT(block_found(d), 0.9);
  EXPECT_EQ(s.ranges.fallback_tiles, 0);
  // The ground's tiles (no block under them) match over a fraction of the search range.
  EXPECT_LT(s.ranges.narrowest, 30) << s.brief();
  EXPECT_LT(s.ranges.mean, 0.6 * (o.dmax - o.dmin + 1)) << s.brief();
}

TEST_F(TallBlock, ResultsDoNotDependOnTheThreadsOrTheCoarseTiles) {
  const MatcherOptions o = matcher(-20, 120);
  StreamOptions a = stream_options(), b = stream_options();
  b.threads = 1;
  b.tile_width = b.tile_height = 128;
  const DisparityRangeGrid ga = coarse_disparity_ranges(*left, *right, o, CoarseRangeOptions{}, a, scratch.dir / "a.tif");
  const DisparityRangeGrid gb = coarse_disparity_ranges(*left, *right, o, CoarseRangeOptions{}, b, scratch.dir / "b.tif");
  // The coarse chip (120 x 80) is one matcher tile in both.
  EXPECT_EQ(ga, gb);
  // Nested ranges set to the fine range (which validate() accepts) are the
  // coarse pass's business, not a reason to refuse: the same grid.
  MatcherOptions nested = o;
  for (SgmOptions* so : {&nested.sgm, &nested.mgm}) so->dmin = o.dmin, so->dmax = o.dmax;
  EXPECT_EQ(coarse_disparity_ranges(*left, *right, nested, CoarseRangeOptions{}, a, scratch.dir / "c.tif"), ga);
  // Nothing is left beside the output.
  EXPECT_TRUE(std::filesystem::is_empty(scratch.dir));
}

// A uniform disparity of -40: the left's first 40 columns have no match, so
// the cells of the first column (x 0..63) have a coarse disparity on ~1/3 of
// their pixels; the bottom-right 128 x 128 pixels of the left have no image.
TEST(CoarseRanges, FallbackRules) {
  constexpr i64 kW = 320, kH = 256;
  constexpr int kD = -40;
  Image<float> l = texture(kW, kH, 11), r(kW, kH);
  const Image<float> other = texture(kW, kH, 12);
  for (i64 y = 0; y < kH; ++y)
    for (i64 q = 0; q < kW; ++q) r(q, y) = q - kD < kW ? l(q - kD, y) : other(q, y);
  for (i64 y = 128; y < kH; ++y)
    for (i64 x = 192; x < kW; ++x) l(x, y) = kNaN;
  const auto left = raster_of(l), right = raster_of(r);
  ScratchDir scratch;
  CoarseRangeOptions co;
  co.min_valid = 0.5;

  // Without ranges of the caller, a short cell takes its measured neighbours'.
  MatcherOptions o = matcher(-80, 20);
  CoarseRangeSummary s;
  DisparityRangeGrid g = coarse_disparity_ranges(*left, *right, o, co, stream_options(), scratch.dir / "d.tif", &s);
  EXPECT_EQ(g.cols(), 5);
  EXPECT_EQ(g.rows(), 4);
  EXPECT_EQ(s.no_image, 4) << s.brief();
  EXPECT_EQ(s.fallback, 4) << s.brief();  // column 0
  EXPECT_EQ(s.measured, 12) << s.brief();
  const auto neighbours = [&](const DisparityRangeGrid& grid, i64 row) {
    DisparityRange u;
    for (i64 r = std::max<i64>(0, row - 1); r <= std::min<i64>(3, row + 1); ++r) u = u.unite(grid.at(1, r));
    return u;
  };
  for (i64 row = 0; row < 4; ++row)
    for (i64 col = 1; col < 5; ++col) {
      const DisparityRange c = g.at(col, row);
      EXPECT_LE(c.min, kD) << col << ", " << row;
      EXPECT_GE(c.max, kD) << col << ", " << row;
      EXPECT_LE(c.width(), 14) << col << ", " << row;
    }
  for (i64 row = 0; row < 4; ++row) EXPECT_EQ(g.at(0, row), neighbours(g, row)) << row;
  // No image: the nearest measured cell's range.
  EXPECT_EQ(g.at(4, 3), g.at(4, 1));
  EXPECT_EQ(g.at(3, 2), g.at(3, 1));
  // A short cell without a measured neighbour nor the caller's range keeps
  // [dmin, dmax]: the pair's first 64 x 64 pixels alone, one short cell.
  Image<float> l1(64, 64), r1(64, 64);
  for (i64 y = 0; y < 64; ++y)
    for (i64 x = 0; x < 64; ++x) l1(x, y) = l(x, y), r1(x, y) = r(x, y);
  const DisparityRangeGrid one =
      coarse_disparity_ranges(*raster_of(l1), *raster_of(r1), o, co, stream_options(), scratch.dir / "d.tif", &s);
  EXPECT_EQ(s.fallback, 1) << s.brief();
  EXPECT_EQ(one.at(0, 0), (DisparityRange{-80, 20}));

  // With ranges of the caller (a plan's), a short cell takes theirs as well.
  DisparityRangeGrid plan(kW, kH, 50);
  for (i64 row = 0; row < plan.rows(); ++row)
    for (i64 col = 0; col < plan.cols(); ++col) plan.set(col, row, DisparityRange{int(-50 - col), -30});
  o.ranges = plan;
  g = coarse_disparity_ranges(*left, *right, o, co, stream_options(), scratch.dir / "d.tif", &s);
  EXPECT_EQ(s.fallback, 4);
  for (i64 row = 0; row < 4; ++row)  // cells 0..1 of the plan: [-51, -30]
    EXPECT_EQ(g.at(0, row), neighbours(g, row).unite(plan.over(Rect{0, row * 64, 64, 64}))) << row;
  EXPECT_EQ(g.at(0, 0).min, -51);
}

// A uniform disparity of -100: columns 0 and 1 of cells (x 0..127) are
// short; column 0 has no measured neighbour and takes the nearest measured
// cell's range (column 2's), column 1 its measured neighbours'.
TEST(CoarseRanges, ShortCellsFarFromMeasuredOnesTakeTheNearest) {
  constexpr i64 kW = 320, kH = 192;
  constexpr int kD = -100;
  const Image<float> l = texture(kW, kH, 31), other = texture(kW, kH, 32);
  Image<float> r(kW, kH);
  for (i64 y = 0; y < kH; ++y)
    for (i64 q = 0; q < kW; ++q) r(q, y) = q - kD < kW ? l(q - kD, y) : other(q, y);
  ScratchDir scratch;
  CoarseRangeOptions co;
  co.min_valid = 0.5;
  CoarseRangeSummary s;
  const DisparityRangeGrid g =
      coarse_disparity_ranges(*raster_of(l), *raster_of(r), matcher(-140, 20), co, stream_options(), scratch.dir / "d.tif", &s);
  EXPECT_EQ(s.fallback, 6) << s.brief();
  for (i64 row = 0; row < 3; ++row) {
    EXPECT_EQ(g.at(0, row), g.at(2, row)) << row;
    DisparityRange u;
    for (i64 rr = std::max<i64>(0, row - 1); rr <= std::min<i64>(2, row + 1); ++rr) u = u.unite(g.at(2, rr));
    EXPECT_EQ(g.at(1, row), u) << row;
    EXPECT_LE(g.at(2, row).min, kD);
    EXPECT_GE(g.at(2, row).max, kD);
  }
}

TEST(CoarseRanges, PlanMatchRangesReadsThePlanOrMeasures) {
  // One plan tile over a 320 x 256 frame (identity H1), matches [-44, -36],
  // RPC bound [-90, 30].
  constexpr i64 kW = 320, kH = 256;
  RectificationPlan plan;
  plan.width = kW;
  plan.height = kH;
  TileRectification t;
  t.core = Rect{0, 0, kW, kH};
  t.disparity_min = -44, t.disparity_max = -36;
  t.rpc_disparity_min = -90, t.rpc_disparity_max = 30;
  plan.tiles.push_back(t);
  ScratchDir scratch;
  const auto path = scratch.dir / "tiles.json";
  std::ofstream(path) << plan.to_json().dump(2);
  Image<float> l = texture(kW, kH, 21), r(kW, kH);
  for (i64 y = 0; y < kH; ++y)
    for (i64 q = 0; q < kW; ++q) r(q, y) = q + 40 < kW ? l(q + 40, y) : 0.0f;
  const auto left = raster_of(l), right = raster_of(r);

  for (const RangeSource src : {RangeSource::Matches, RangeSource::Rpc}) {
    PlanRangeOptions po;
    po.source = src;
    MatcherOptions o = matcher(0, 0);
    const CoarseRangeSummary s = plan_match_ranges(o, path, po, {}, *left, *right, stream_options(), scratch.dir / "d.tif");
    EXPECT_EQ(s.cells, 0);
    EXPECT_EQ(o.ranges, read_plan_disparity_ranges(path, po));
    EXPECT_EQ(o.dmin, src == RangeSource::Rpc ? -90 : -44);
    EXPECT_EQ(o.dmax, src == RangeSource::Rpc ? 30 : -36);
  }
  PlanRangeOptions po;
  po.source = RangeSource::Coarse;
  MatcherOptions o = matcher(0, 0);
  const CoarseRangeSummary s = plan_match_ranges(o, path, po, {}, *left, *right, stream_options(), scratch.dir / "d.tif");
  EXPECT_EQ(s.searched, (DisparityRange{-96, 36})) << s.brief();  // the RPC bound, scaled down and widened
  EXPECT_GT(s.measured, 0);
  EXPECT_EQ(o.ranges.cell(), CoarseRangeOptions{}.cell);
  EXPECT_LE(o.dmin, -40);
  EXPECT_GE(o.dmax, -40);
  EXPECT_LT(o.dmax - o.dmin, 30) << s.brief();
  EXPECT_EQ(parse_range_source("coarse"), RangeSource::Coarse);
  EXPECT_EQ(range_source_name(RangeSource::Coarse), "coarse");
}

TEST(CoarseRanges, BadOptionsAndInputsAreInputErrors) {
  auto bad = [](auto change) {
    CoarseRangeOptions o;
    change(o);
    return testing::input_error([&] { o.validate(); });
  };
  EXPECT_NE(bad([](auto& o) { o.factor = 1; }).find("coarse range option factor = 1: must lie in 2..16"), std::string::npos);
  EXPECT_NE(bad([](auto& o) { o.cell = 50; }).find("cell = 50: must be a multiple of factor = 4"), std::string::npos);
  EXPECT_NE(bad([](auto& o) { o.halo = 100; }).find("halo = 100"), std::string::npos);
  EXPECT_NE(bad([](auto& o) { o.trim = 0.3; }).find("trim = 0.3"), std::string::npos);
  EXPECT_NE(bad([](auto& o) { o.min_valid = 0; }).find("min_valid = 0"), std::string::npos);
  EXPECT_NE(bad([](auto& o) { o.margin = -1; }).find("margin = -1"), std::string::npos);
  EXPECT_EQ(bad([](auto&) {}), "");

  const ImageRaster<float> a(100, 80, 1), b(100, 60, 1);
  ScratchDir scratch;
  const std::string rows = testing::input_error(
      [&] { coarse_disparity_ranges(a, b, matcher(0, 10), {}, stream_options(), scratch.dir / "d.tif"); });
  EXPECT_NE(rows.find("same number of rows"), std::string::npos) << rows;
  const std::string where =
      testing::input_error([&] { coarse_disparity_ranges(a, a, matcher(0, 10), {}, stream_options(), {}); });
  EXPECT_NE(where.find("scratch"), std::string::npos) << where;
  MatcherOptions wrong_grid = matcher(0, 10);
  wrong_grid.ranges = DisparityRangeGrid(90, 80, 10);
  wrong_grid.ranges.set(0, 0, DisparityRange{0, 5});
  const std::string grid = testing::input_error(
      [&] { coarse_disparity_ranges(a, a, wrong_grid, {}, stream_options(), scratch.dir / "d.tif"); });
  EXPECT_NE(grid.find("90 x 80"), std::string::npos) << grid;
  PlanRangeOptions po;
  po.source = RangeSource::Coarse;
  MatcherOptions o = matcher(0, 10);
  const std::string missing = testing::input_error([&] {
    plan_match_ranges(o, scratch.dir / "missing.json", po, {}, a, a, stream_options(), scratch.dir / "d.tif");
  });
  EXPECT_NE(missing.find("missing.json"), std::string::npos) << missing;
}

}  // namespace
}  // namespace tessera::stereo
