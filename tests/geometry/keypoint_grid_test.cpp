// Tests of the per-image keypoint grid (keypoint_grid.hpp) on the real
// Pleiades image: each window holds exactly detect_sift's keypoints of its
// padded window that lie in its core, strongest first; the grid does not
// depend on the thread count; a small budget gives smaller windows that
// still cover the image; inside() is the strongest of a rect; the file
// round-trips byte for byte and every damaged file is an InputError that
// names it.
#include "tessera/geometry/keypoint_grid.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iterator>
#include <limits>
#include <tuple>

#include "tessera/core/error.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "temp_dir.hpp"
#include "test_data.hpp"

namespace tessera::geometry {
namespace {

std::string read_bytes(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void write_bytes(const std::filesystem::path& p, const std::string& bytes) {
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out << bytes;
}

bool pixel_in(const Eigen::Vector2d& p, const Rect& r) {
  return r.contains(static_cast<i64>(std::floor(p.x() + 0.5)), static_cast<i64>(std::floor(p.y() + 0.5)));
}

const KeypointGrid& pleiades_grid() {
  static const KeypointGrid grid = [] {
    StreamOptions so;
    so.threads = 2;
    return detect_keypoint_grid(*raster::GdalSource::open(testing::pleiades(1)), KeypointGridOptions{}, so);
  }();
  return grid;
}

TEST(KeypointGrid, EveryWindowHoldsTheSiftOfItsPaddedWindowInsideItsCore) {
  const KeypointGrid& g = pleiades_grid();
  ASSERT_EQ(g.width, 1024);
  ASSERT_EQ(g.windows.size(), 9u);  // 500, 500, 24 each way
  ASSERT_EQ(g.first.size(), 10u);
  i64 covered = 0;
  for (std::size_t w = 0; w < g.windows.size(); ++w) {
    covered += g.windows[w].area();
    for (std::size_t k = g.first[w]; k < g.first[w + 1]; ++k) {
      EXPECT_TRUE(pixel_in(g.set.keypoints[k].p, g.windows[w])) << "keypoint " << k << " of window " << w;
      if (k > g.first[w]) {
        EXPECT_GE(g.set.keypoints[k - 1].response, g.set.keypoints[k].response);
      }
    }
  }
  EXPECT_EQ(covered, 1024 * 1024);
  EXPECT_GT(g.set.keypoints.size(), 4000u);
  EXPECT_EQ(g.set.descriptors.size(), 128 * g.set.keypoints.size());

  // Window 0 (NaN outside the image) and window 4 (inside) against SIFT on
  // the same padded pixels.
  const auto source = raster::GdalSource::open(testing::pleiades(1));
  for (const std::size_t w : {std::size_t{0}, std::size_t{4}}) {
    const Rect padded = g.windows[w].expanded(32);
    Image<float> pixels(padded);
    for (i64 y = padded.y; y < padded.bottom(); ++y)
      for (i64 x = padded.x; x < padded.right(); ++x) pixels(x, y) = std::numeric_limits<float>::quiet_NaN();
    const Rect inside = padded.intersect(Rect{0, 0, 1024, 1024});
    Image<float> part(inside);
    source->read_as(0, inside, AnyView::of(part.view()));
    for (i64 y = inside.y; y < inside.bottom(); ++y)
      for (i64 x = inside.x; x < inside.right(); ++x) pixels(x, y) = part(x, y);
    const KeypointSet all = detect_sift(pixels.cview(), KeypointGridOptions{}.sift);
    const KeypointSet mine = g.window_keypoints(w);
    std::vector<std::size_t> expected;
    for (std::size_t k = 0; k < all.keypoints.size(); ++k)
      if (pixel_in(all.keypoints[k].p, g.windows[w])) expected.push_back(k);
    ASSERT_EQ(mine.keypoints.size(), expected.size()) << "window " << w;
    ASSERT_GT(expected.size(), 500u);
    for (std::size_t i = 0; i < expected.size(); ++i) {
      EXPECT_EQ(mine.keypoints[i].p, all.keypoints[expected[i]].p);
      EXPECT_TRUE(std::equal(mine.descriptors.begin() + 128 * long(i), mine.descriptors.begin() + 128 * long(i + 1),
                             all.descriptors.begin() + 128 * long(expected[i])));
    }
  }
}

TEST(KeypointGrid, TheSameForAnyThreadCountAndItsFileRoundTrips) {
  testing::TempDir dir("keypoint-grid");
  StreamOptions one;
  one.threads = 1;
  const KeypointGrid g1 = detect_keypoint_grid(*raster::GdalSource::open(testing::pleiades(1)), {}, one);
  write_keypoint_grid(g1, dir.path() / "one.kp");
  write_keypoint_grid(pleiades_grid(), dir.path() / "two.kp");
  EXPECT_EQ(read_bytes(dir.path() / "one.kp"), read_bytes(dir.path() / "two.kp"));

  const KeypointGrid back = read_keypoint_grid(dir.path() / "two.kp");
  write_keypoint_grid(back, dir.path() / "again.kp");
  EXPECT_EQ(read_bytes(dir.path() / "again.kp"), read_bytes(dir.path() / "two.kp"));
  EXPECT_EQ(back.bytes(), pleiades_grid().bytes());

  // Reading the strongest 100 per window is keep_strongest(100).
  KeypointGrid strongest = pleiades_grid();
  strongest.keep_strongest(100);
  const KeypointGrid capped = read_keypoint_grid(dir.path() / "two.kp", 100);
  ASSERT_EQ(capped.first, strongest.first);
  EXPECT_EQ(capped.set.descriptors, strongest.set.descriptors);
  EXPECT_EQ(capped.options.sift.max_keypoints, 100);
  for (std::size_t w = 0; w < capped.windows.size(); ++w) EXPECT_LE(capped.first[w + 1] - capped.first[w], 100u);
}

TEST(KeypointGrid, InsideIsTheStrongestOfTheRect) {
  const KeypointGrid& g = pleiades_grid();
  const Rect r{380, 420, 300, 250};  // meets four windows
  const KeypointSet got = g.inside(r, 500);
  std::vector<Keypoint> expected;
  for (const Keypoint& k : g.set.keypoints)
    if (pixel_in(k.p, r)) expected.push_back(k);
  ASSERT_GT(expected.size(), 600u);
  std::sort(expected.begin(), expected.end(), [](const Keypoint& a, const Keypoint& b) {
    return std::make_tuple(-a.response, a.p.y(), a.p.x()) < std::make_tuple(-b.response, b.p.y(), b.p.x());
  });
  ASSERT_EQ(got.keypoints.size(), 500u);
  for (std::size_t i = 0; i < 500; ++i) EXPECT_EQ(got.keypoints[i].p, expected[i].p) << i;
  EXPECT_EQ(g.inside(r, 0).keypoints.size(), expected.size());
  EXPECT_TRUE(g.inside(Rect{2000, 2000, 10, 10}, 10).keypoints.empty());
}

TEST(KeypointGrid, ASmallBudgetGivesSmallerWindowsThatCoverTheImage) {
  StreamOptions so;
  so.threads = 1;
  so.memory_budget = sift_detect_bytes(300, 300, KeypointGridOptions{}.sift) + (8LL << 20);
  const KeypointGrid g = detect_keypoint_grid(*raster::GdalSource::open(testing::pleiades(1)), {}, so);
  EXPECT_LT(g.options.window, 500);
  EXPECT_GE(g.options.window, 64);
  i64 covered = 0;
  for (const Rect& w : g.windows) covered += w.area();
  EXPECT_EQ(covered, 1024 * 1024);
  EXPECT_GT(g.set.keypoints.size(), 4000u);
}

TEST(KeypointGrid, DamagedFilesAreInputErrorsNamingTheFile) {
  testing::TempDir dir("keypoint-grid-bad");
  const auto good = dir.path() / "good.kp";
  write_keypoint_grid(pleiades_grid(), good);
  const std::string bytes = read_bytes(good);
  const auto expect_error = [&](const std::string& content, const std::string& what) {
    const auto bad = dir.path() / "bad.kp";
    write_bytes(bad, content);
    try {
      read_keypoint_grid(bad);
      ADD_FAILURE() << "no error for " << what;
    } catch (const InputError& e) {
      const std::string m = e.what();
      EXPECT_NE(m.find(bad.string()), std::string::npos) << m;
      EXPECT_NE(m.find(what), std::string::npos) << m;
    }
  };
  expect_error("", "too short");
  expect_error(bytes.substr(0, 50), "too short");
  expect_error(bytes.substr(0, bytes.size() - 1000), "promises");
  std::string magic = bytes;
  magic[3] = 'X';
  expect_error(magic, "not a keypoint file");
  std::string flipped = bytes;
  flipped[bytes.size() / 2] = static_cast<char>(flipped[bytes.size() / 2] ^ 0x40);
  expect_error(flipped, "checksum");
  std::string version = bytes;
  version[8] = 7;
  expect_error(version, "version 7");
  EXPECT_THROW(read_keypoint_grid(dir.path() / "missing.kp"), InputError);
  EXPECT_THROW(read_keypoint_grid(dir.path()), InputError);

  KeypointGridOptions o;
  o.window = 63;
  EXPECT_THROW(o.validate(), InputError);
  o.window = 500;
  o.margin = -1;
  EXPECT_THROW(o.validate(), InputError);
}

}  // namespace
}  // namespace tessera::geometry
