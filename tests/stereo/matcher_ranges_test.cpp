// Per-tile disparity ranges in the matcher (matcher.hpp):
//  * a pair whose true disparity jumps from -60 (left half) to +40 (right
//    half) is matched exactly with narrow per-tile ranges around each, while
//    a chip-wide range of the same width fails on one half;
//  * per-tile ranges that agree everywhere give the chip-wide result bit for
//    bit;
//  * the memory the kernel declares (SGM scratch, OpenCV per-tile bytes) is
//    that of the widest tile, and the stream's accounted peak stays within
//    the budget;
//  * a rectification plan's per-tile ranges become a grid in the rectified
//    frame, the same from memory and from tiles.json; a malformed tiles.json
//    is an InputError naming the file and the key.
// Synthetic data only; each test runs in well under a second.
#include <gtest/gtest.h>
#include <unistd.h>

#include <array>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>

#include "tessera/stereo/matcher.hpp"
#include "tessera/stereo/rectify.hpp"

namespace tessera::stereo {
namespace {

constexpr i64 kW = 400, kH = 160;
constexpr int kLeftD = -60, kRightD = 40;
int true_disparity(i64 x) { return x < kW / 2 ? kLeftD : kRightD; }

// Box-filtered noise (so census sees structure at every scale it uses).
Image<float> texture(std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0, 255);
  Image<float> noise(kW, kH), out(kW, kH);
  for (i64 i = 0; i < kW * kH; ++i) noise.data()[i] = u(rng);
  for (i64 y = 0; y < kH; ++y)
    for (i64 x = 0; x < kW; ++x) {
      float s = 0;
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) s += noise(std::clamp<i64>(x + dx, 0, kW - 1), std::clamp<i64>(y + dy, 0, kH - 1));
      out(x, y) = s / 9;
    }
  return out;
}

class MatcherRanges : public ::testing::Test {
 protected:
  void SetUp() override {
    // Left pixel x is seen at right column x + D(x), exactly: the right view
    // shows the left half shifted by -60 and the right half by +40; the
    // columns between (140..239) show an unrelated texture.
    const Image<float> l = texture(7), other = texture(8);
    Image<float> r(kW, kH);
    for (i64 y = 0; y < kH; ++y)
      for (i64 q = 0; q < kW; ++q) {
        const i64 from_left = q - kLeftD, from_right = q - kRightD;
        if (from_left >= 0 && from_left < kW / 2) r(q, y) = l(from_left, y);
        else if (from_right >= kW / 2 && from_right < kW) r(q, y) = l(from_right, y);
        else r(q, y) = other(q, y);
      }
    std::vector<Image<float>> lb, rb;
    lb.push_back(l.clone());
    rb.push_back(std::move(r));
    left = std::make_unique<ImageRaster<float>>(std::move(lb));
    right = std::make_unique<ImageRaster<float>>(std::move(rb));
  }

  static MatcherOptions base_options() {
    MatcherOptions o;
    o.sgm.census_width = 5;
    o.sgm.census_height = 5;
    o.sgm.intensity_min = 0;
    o.sgm.intensity_max = 255;
    o.opencv.intensity_min = 0;
    o.opencv.intensity_max = 255;
    return o;
  }

  // Cells of 20 px: [-66, -54] left of the jump, [34, 46] right of it; with
  // the default range_margin of 2 a tile on one side matches over 17 values.
  static DisparityRangeGrid two_halves() {
    DisparityRangeGrid g(kW, kH, 20);
    for (i64 r = 0; r < g.rows(); ++r)
      for (i64 c = 0; c < g.cols(); ++c)
        g.set(c, r, c * 20 < kW / 2 ? DisparityRange{kLeftD - 6, kLeftD + 6} : DisparityRange{kRightD - 6, kRightD + 6});
    return g;
  }

  Image<float> run(const MatcherOptions& o, MatchSummary* summary = nullptr, i64 tile = 100) {
    ImageRaster<float> disp(kW, kH, 1, 0.0f);
    StreamOptions so;
    so.tile_width = so.tile_height = tile;
    so.threads = 2;
    so.memory_budget = 256LL << 20;
    const MatchSummary s = match_rasters(*left, *right, disp, nullptr, o, so);
    if (summary) *summary = s;
    return disp.band(0).clone();
  }

  // Fraction of the pixels of columns [x0, x1) whose match lies inside the
  // right view that got their true disparity (within 0.5 px).
  static double fraction_exact(const Image<float>& d, i64 x0, i64 x1) {
    i64 n = 0, ok = 0;
    for (i64 y = 0; y < kH; ++y)
      for (i64 x = x0; x < x1; ++x) {
        const i64 q = x + true_disparity(x);
        if (q < 0 || q >= kW) continue;
        ++n;
        ok += std::isfinite(d(x, y)) && std::abs(d(x, y) - float(true_disparity(x))) <= 0.5f;
      }
    return n ? double(ok) / double(n) : 0.0;
  }

  std::unique_ptr<ImageRaster<float>> left, right;
};

TEST_F(MatcherRanges, PerTileRangesFindWhatOneNarrowRangeCannot) {
  MatcherOptions o = base_options();
  o.ranges = two_halves();
  o.dmin = kLeftD - 8;  // the fallback; no tile uses it here
  o.dmax = kLeftD + 8;
  MatchSummary s;
  const Image<float> tiled = run(o, &s);
  const double left_ok = fraction_exact(tiled, 0, kW / 2), right_ok = fraction_exact(tiled, kW / 2, kW);
  std::printf("per-tile ranges: %.2f %% / %.2f %% exact on the left / right half; %s\n", 100 * left_ok,
              100 * right_ok, s.brief().c_str());
  EXPECT_GT(left_ok, 0.97);
  EXPECT_GT(right_ok, 0.97);
  EXPECT_EQ(s.ranges.tiles, 8);
  EXPECT_EQ(s.ranges.fallback_tiles, 0);
  EXPECT_EQ(s.ranges.narrowest, 17);
  // Tiles whose window (core + the path margin) straddles the jump take the union.
  EXPECT_EQ(s.ranges.widest, kRightD + 8 - (kLeftD - 8) + 1);
  EXPECT_EQ(s.disparities, s.ranges.widest);

  // Against a whole-image run over the union of the ranges: pixels where
  // one has a disparity and the other not, or both differ by > 1 px.
  MatcherOptions wide = base_options();
  wide.dmin = kLeftD - 8;
  wide.dmax = kRightD + 8;
  MatchSummary ws;
  const Image<float> whole = run(wide, &ws, 1000);
  ASSERT_EQ(ws.stream.tiles, 1);
  i64 differ = 0, matchable = 0, differ_matchable = 0;
  for (i64 y = 0; y < kH; ++y)
    for (i64 x = 0; x < kW; ++x) {
      const float u = whole(x, y), v = tiled(x, y);
      const bool d = std::isnan(u) != std::isnan(v) || (!std::isnan(u) && std::abs(u - v) > 1.0f);
      const i64 q = x + true_disparity(x);
      const bool m = q >= 0 && q < kW;
      differ += d;
      matchable += m;
      differ_matchable += d && m;
    }
  // The ranges differ here (17 vs 117 disparities on most pixels), so the
  // uniqueness and left-right checks decide a few pixels differently
  // (measured 1.24 % of all pixels, 0.71 % of those with a true match);
  // both are 98.5 % exact. Where the ranges agree the tiled result is the
  // chip-wide one bit for bit (next test), which matcher_tile_test.cpp
  // compares with a whole-image run (< 0.5 %).
  const double f = double(differ) / double(kW * kH), fm = double(differ_matchable) / double(matchable);
  std::printf("per-tile ranges (tiles of 100) vs whole image over [%d, %d]: %.3f %% of all pixels, %.3f %% of those "
              "with a true match differ by > 1 px\n",
              wide.dmin, wide.dmax, 100 * f, 100 * fm);
  EXPECT_LT(f, 0.02);
  EXPECT_LT(fm, 0.015);

  // One chip-wide range of the same width, around either disparity: the
  // other half is lost.
  for (const int centre : {kLeftD, kRightD}) {
    MatcherOptions c = base_options();
    c.dmin = centre - 8;
    c.dmax = centre + 8;
    const Image<float> chip = run(c);
    const double l = fraction_exact(chip, 0, kW / 2), r = fraction_exact(chip, kW / 2, kW);
    std::printf("chip-wide [%d, %d]: %.2f %% / %.2f %% exact\n", c.dmin, c.dmax, 100 * l, 100 * r);
    EXPECT_LT(centre == kLeftD ? r : l, 0.05);
    EXPECT_GT(centre == kLeftD ? l : r, 0.97);
  }
}

TEST_F(MatcherRanges, AgreeingRangesGiveTheChipWideResult) {
  MatcherOptions chip = base_options();
  chip.dmin = -70;
  chip.dmax = 50;
  MatcherOptions grid = chip;
  grid.range_margin = 0;
  grid.ranges = DisparityRangeGrid(kW, kH, 40);
  for (i64 r = 0; r < grid.ranges.rows(); ++r)
    for (i64 c = 0; c < grid.ranges.cols(); ++c) grid.ranges.set(c, r, DisparityRange{-70, 50});
  grid.dmin = 0;  // the fallback differs, but no tile falls back
  grid.dmax = 10;
  const Image<float> a = run(chip), b = run(grid);
  EXPECT_EQ(std::memcmp(a.data(), b.data(), sizeof(float) * kW * kH), 0);
  // Both halves are found with the wide range too (the reference result).
  EXPECT_GT(fraction_exact(a, 0, kW / 2), 0.97);
  EXPECT_GT(fraction_exact(a, kW / 2, kW), 0.97);
}

TEST_F(MatcherRanges, TilesWithoutInformationUseTheChipWideRange) {
  MatcherOptions o = base_options();
  o.ranges = DisparityRangeGrid(kW, kH, 20);
  // Only the left half is known; the right-most tiles (window x >= 252)
  // touch no known cell and fall back to [dmin, dmax].
  for (i64 r = 0; r < o.ranges.rows(); ++r)
    for (i64 c = 0; c < 10; ++c) o.ranges.set(c, r, DisparityRange{kLeftD - 6, kLeftD + 6});
  o.dmin = kRightD - 8;
  o.dmax = kRightD + 8;
  MatchSummary s;
  const Image<float> d = run(o, &s);
  EXPECT_EQ(s.ranges.fallback_tiles, 2);
  EXPECT_EQ(s.ranges.envelope, (DisparityRange{kLeftD - 8, kRightD + 8}));
  EXPECT_GT(fraction_exact(d, 0, kW / 2), 0.97);
  // Columns 300..359 only (their matches run into the right view's edge):
  // measured 96.8 %.
  EXPECT_GT(fraction_exact(d, 300, kW), 0.95);
}

TEST(MatcherRangesMemory, DeclaredMemoryFollowsTheWidestTile) {
  MatcherOptions o;
  o.sgm.intensity_min = o.opencv.intensity_min = 0;
  o.sgm.intensity_max = o.opencv.intensity_max = 255;
  o.range_margin = 0;
  o.dmin = 0;
  o.dmax = 9;
  o.ranges = DisparityRangeGrid(kW, kH, 20);
  for (i64 r = 0; r < o.ranges.rows(); ++r)
    for (i64 c = 0; c < o.ranges.cols(); ++c) o.ranges.set(c, r, DisparityRange{0, 9});
  Image<float> tex = texture(3);
  std::vector<Image<float>> lb, rb;
  lb.push_back(tex.clone());
  rb.push_back(std::move(tex));
  ImageRaster<float> left(std::move(lb)), right(std::move(rb));
  ImageRaster<float> disp(kW, kH, 1, 0.0f);
  StreamOptions so;
  so.tile_width = so.tile_height = 100;
  so.threads = 2;
  // A tile's left window is its core grown by the margin m on every side,
  // clipped to the 400 x 160 raster: the largest, 100 + 2m wide (inner tile
  // columns) and 100 + m tall (first tile row, clipped at the top), belongs
  // to tiles (1, 0) and (2, 0); tile (2, 0) also touches the wide cell set
  // below.
  const i64 win = 100 + 2 * o.path_margin, win_h = 100 + o.path_margin;
  const std::int64_t narrow = sgm_scratch_bytes(win, win_h, win + 9, win_h, o.sgm_options(DisparityRange{0, 9}));
  MatchSummary s = match_rasters(left, right, disp, nullptr, o, so);
  EXPECT_EQ(s.stream.worker_bytes, narrow);
  EXPECT_EQ(s.ranges.widest, 10);

  // One wide cell: every tile whose window touches it matches over 0..199,
  // and the workers' state is that tile's.
  o.ranges.set(15, 3, DisparityRange{0, 199});
  const std::int64_t wide = sgm_scratch_bytes(win, win_h, win + 199, win_h, o.sgm_options(DisparityRange{0, 199}));
  EXPECT_GT(wide, 4 * narrow);
  so.memory_budget = 3 * wide;
  s = match_rasters(left, right, disp, nullptr, o, so);
  EXPECT_EQ(s.stream.worker_bytes, wide);
  EXPECT_EQ(s.stream.threads, 2);
  EXPECT_LE(s.stream.accounted_peak, so.memory_budget);
  EXPECT_EQ(s.disparities, 200);
  EXPECT_EQ(s.ranges.widest, 200);
  EXPECT_EQ(s.ranges.narrowest, 10);
  const Image<float> two_workers = disp.band(0).clone();

  // OpenCV's buffers are per-tile bytes, the widest tile's.
  MatcherOptions cv = o;
  cv.algo = MatcherAlgo::OpenCvSgbm;
  const MatchSummary c = match_rasters(left, right, disp, nullptr, cv, so);
  EXPECT_EQ(c.stream.worker_bytes, 0);
  EXPECT_GE(c.stream.tile_bytes, opencv_sgbm_bytes(win, win_h, cv.opencv_options(DisparityRange{0, 199})));

  // A budget that holds one worker's state beside a tile, not two: the
  // engine runs one worker, with the same tiles and so the same result.
  so.memory_budget = 2 * wide - (1 << 20);
  s = match_rasters(left, right, disp, nullptr, o, so);
  EXPECT_EQ(s.stream.threads, 1) << s.stream.fit;
  EXPECT_EQ(s.stream.tile_width, 100) << s.stream.fit;
  EXPECT_NE(s.stream.fit.find("1 of 2 workers"), std::string::npos) << s.stream.fit;
  EXPECT_EQ(std::memcmp(two_workers.data(), disp.band(0).data(), sizeof(float) * kW * kH), 0);
  // Not even one tile of the smallest side the matcher allows: refused
  // before any pixel.
  so.memory_budget = 4 << 20;
  EXPECT_THROW(match_rasters(left, right, disp, nullptr, o, so), InputError);
}

// The message of the InputError options.validate() throws ("no error" if none).
template <class Options>
std::string validation_message(const Options& options) {
  try {
    options.validate();
  } catch (const InputError& e) {
    return e.what();
  }
  return "no error";
}

TEST(MatcherRangesOptions, BadRangesAreInputErrors) {
  EXPECT_THROW(DisparityRangeGrid(0, 10, 10), InputError);
  MatcherOptions o;
  o.ranges = DisparityRangeGrid(100, 100, 10);
  o.ranges.set(0, 0, DisparityRange{-1999, 1999});
  o.range_margin = 5;
  EXPECT_EQ(validation_message(o),
            "matcher option ranges = [-2004, 2004] overall (with range_margin = 5): must lie in [-2000, 2000]");
  o.range_margin = 501;
  EXPECT_EQ(validation_message(o), "matcher option range_margin = 501: must lie in 0..500");
  EXPECT_THROW(parse_range_source("lidar"), InputError);
  EXPECT_EQ(parse_range_source("rpc"), RangeSource::Rpc);
}

TEST(DisparityRangeGrid, UnionOverCellsAndNearestFill) {
  DisparityRangeGrid g(100, 60, 20);  // 5 x 3 cells
  EXPECT_EQ(g.cols(), 5);
  EXPECT_EQ(g.rows(), 3);
  g.set(0, 0, DisparityRange{-5, 0});
  g.include(0, 0, DisparityRange{3, 4});
  g.set(4, 2, DisparityRange{10, 12});
  EXPECT_EQ(g.at(0, 0), (DisparityRange{-5, 4}));
  EXPECT_EQ(g.over(Rect{0, 0, 20, 20}), (DisparityRange{-5, 4}));
  EXPECT_TRUE(g.over(Rect{20, 0, 60, 60}).empty());  // stops short of (4, 2)
  EXPECT_EQ(g.over(Rect{-50, -50, 500, 500}), (DisparityRange{-5, 12}));
  EXPECT_EQ(g.known_cells(), 2);
  g.fill_unknown_from_nearest();
  EXPECT_EQ(g.known_cells(), 15);
  EXPECT_EQ(g.at(1, 0), (DisparityRange{-5, 4}));
  EXPECT_EQ(g.at(4, 1), (DisparityRange{10, 12}));
}

// A plan of two side-by-side tiles of 100 x 100 (unrectified), placed in a
// rectified frame by H1 (a rotation by `angle` about (100, 50) plus a shift).
RectificationPlan two_tile_plan(double angle_deg) {
  RectificationPlan plan;
  plan.width = 300;
  plan.height = 200;
  plan.tiles_cols = 2;
  plan.tiles_rows = 1;
  const double a = angle_deg * M_PI / 180, c = std::cos(a), s = std::sin(a);
  Eigen::Matrix3d R;
  R << c, -s, 100 - c * 100 + s * 50 + 50, s, c, 50 - s * 100 - c * 50 + 50, 0, 0, 1;
  for (int i = 0; i < 2; ++i) {
    TileRectification t;
    t.id = i;
    t.core = Rect{100 * i, 0, 100, 100};
    t.H1 = R;
    t.disparity_min = i == 0 ? -10.4 : 5.2;
    t.disparity_max = i == 0 ? -5.5 : 9.9;
    t.rpc_disparity_min = -40;
    t.rpc_disparity_max = 30.5;
    plan.tiles.push_back(t);
  }
  return plan;
}

TEST(PlanRanges, TilesArePaintedThroughTheirHomography) {
  PlanRangeOptions po;
  po.cell = 10;
  po.footprint_margin_px = 0;
  po.fill_unknown = false;
  const DisparityRangeGrid g = plan_disparity_ranges(two_tile_plan(0), po);
  EXPECT_EQ(g.width(), 300);
  EXPECT_EQ(g.cols(), 30);
  // No rotation: tile 0 covers rectified x in [50, 150), y in [50, 150).
  EXPECT_EQ(g.at(5, 5), (DisparityRange{-11, -5}));
  EXPECT_EQ(g.at(14, 14), (DisparityRange{-11, -5}));
  EXPECT_EQ(g.at(15, 5), (DisparityRange{5, 10}));
  EXPECT_EQ(g.at(24, 14), (DisparityRange{5, 10}));
  EXPECT_TRUE(g.at(4, 5).empty());
  EXPECT_TRUE(g.at(5, 15).empty());
  EXPECT_EQ(g.known_cells(), 20 * 10);

  // Rotated by 30 degrees: the cells along the image's diagonal belong to
  // it; a cell in a corner of the quads' bounding box does not.
  const DisparityRangeGrid r = plan_disparity_ranges(two_tile_plan(30), po);
  EXPECT_FALSE(r.at(15, 10).empty());  // the rotation centre (150, 100)
  const RectificationPlan rp = two_tile_plan(30);
  // The bounding box of tile 0's quad holds its corner cell only outside the quad.
  double x0 = 1e9, y0 = 1e9;
  const std::array<std::array<double, 2>, 4> outline{{{-0.5, -0.5}, {99.5, -0.5}, {99.5, 99.5}, {-0.5, 99.5}}};
  for (const auto& [px, py] : outline) {
    const Eigen::Vector3d h = rp.tiles[0].H1 * Eigen::Vector3d(px, py, 1);
    x0 = std::min(x0, h.x());
    y0 = std::min(y0, h.y());
  }
  const i64 corner_col = static_cast<i64>(std::floor((x0 + 0.5) / 10)), corner_row = static_cast<i64>(std::floor((y0 + 0.5) / 10));
  EXPECT_TRUE(r.at(corner_col, corner_row).empty()) << corner_col << ", " << corner_row;
  po.fill_unknown = true;
  EXPECT_EQ(plan_disparity_ranges(two_tile_plan(30), po).known_cells(), 30 * 20);

  po.source = RangeSource::Rpc;
  po.fill_unknown = false;
  EXPECT_EQ(plan_disparity_ranges(two_tile_plan(0), po).at(5, 5), (DisparityRange{-40, 31}));
  // The margin grows each footprint by whole cells here (10 px = one cell).
  po.footprint_margin_px = 10;
  EXPECT_EQ(plan_disparity_ranges(two_tile_plan(0), po).at(4, 4), (DisparityRange{-40, 31}));
}

TEST(PlanRanges, TilesJsonGivesTheSameGridAndClearErrors) {
  const auto dir = std::filesystem::temp_directory_path() / ("tessera_ranges_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const auto path = dir / "tiles.json";
  const RectificationPlan plan = two_tile_plan(20);
  std::ofstream(path) << plan.to_json().dump(2);
  for (const RangeSource src : {RangeSource::Matches, RangeSource::Rpc}) {
    PlanRangeOptions po;
    po.source = src;
    po.cell = 16;
    EXPECT_EQ(read_plan_disparity_ranges(path, po), plan_disparity_ranges(plan, po));
  }

  auto message = [&](const std::string& text) {
    std::ofstream(path) << text;
    try {
      read_plan_disparity_ranges(path, PlanRangeOptions{});
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  nlohmann::json j = plan.to_json();
  j["tiles"][1].erase("H1");
  std::string m = message(j.dump());
  EXPECT_NE(m.find(path.string()), std::string::npos) << m;
  EXPECT_NE(m.find("tile 1 has no \"H1\""), std::string::npos) << m;
  j = plan.to_json();
  j["tiles"][0]["disparity_range"] = "wide";
  m = message(j.dump());
  EXPECT_NE(m.find("tile 0 disparity_range must be [min, max]"), std::string::npos) << m;
  m = message("{ not json");
  EXPECT_NE(m.find("not valid JSON"), std::string::npos) << m;
  EXPECT_NE(m.find(path.string()), std::string::npos) << m;
  m = message("{\"tiles\": []}");
  EXPECT_NE(m.find("rectified_width"), std::string::npos) << m;
  EXPECT_THROW(read_plan_disparity_ranges(dir / "missing.json", PlanRangeOptions{}), InputError);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace tessera::stereo
