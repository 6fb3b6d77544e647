// The synthetic scene: labels consistent with the DSM, determinism for a
// seed, tiled evaluation equal to whole evaluation, plausible content.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <map>

#include "tessera/core/error.hpp"
#include "tessera/geometry/synth/scene.hpp"
#include "input_error.hpp"

namespace tessera::geometry::synth {
namespace {

SceneOptions small_scene(std::uint64_t seed) {
  SceneOptions o;
  o.seed = seed;
  o.size_m = 450;  // 1500 x 1500 cells
  return o;
}

TEST(SynthScene, LabelsAreConsistentWithTheDsm) {
  const Scene scene(small_scene(1));
  std::printf("%s\n", scene.summary().brief().c_str());
  const Rect all{0, 0, scene.width(), scene.height()};
  Image<float> dsm(all);
  Image<std::uint8_t> labels(all);
  scene.evaluate_tile(dsm.view(), labels.view(), {});
  std::map<int, i64> count;
  i64 bad = 0;
  const double water = scene.summary().water_level_m;
  for (i64 y = 0; y < all.height; y += 1)
    for (i64 x = 0; x < all.width; x += 1) {
      const Eigen::Vector2d p = scene.cell_to_grid(static_cast<double>(x), static_cast<double>(y));
      const double above = dsm(x, y) - scene.ground_height(p.x(), p.y());
      const auto label = static_cast<Label>(labels(x, y));
      ++count[labels(x, y)];
      bool ok = true;
      switch (label) {
        // Walls are at least 3 m and crowns start at least 2.1 m above the ground at
        // the object's centre; the gentle terrain slope under a footprint takes a
        // few decimetres off that at the edges.
        case Label::Building: ok = above > 2.0 && above < 62; break;
        case Label::Tree: ok = above > 1.5 && above < 16.5; break;
        case Label::Ground:
        case Label::Road: ok = std::abs(above) < 1e-3; break;
        case Label::Water: ok = std::abs(dsm(x, y) - water) < 1e-3; break;
        default: ok = false;
      }
      // (float rounding of the stored heights: 1 mm)
      ok = ok && dsm(x, y) >= scene.summary().ground_min_m - 1e-3 && dsm(x, y) <= scene.summary().surface_max_m + 1e-3;
      if (!ok && bad++ < 5) std::printf("bad cell (%lld, %lld) label %d: height %.3f, %.3f above ground\n", (long long)x, (long long)y, labels(x, y), dsm(x, y), above);
    }
  EXPECT_EQ(bad, 0);
  const double n = static_cast<double>(all.area());
  for (auto [label, c] : count) std::printf("label %d: %.1f%%\n", label, 100.0 * c / n);
  // Every class is present in a sensible share (figures measured for seed 1).
  // Measured: ground 44.2%, tree 4.7%, building 14.8%, water 3.3%, road 32.9%.
  EXPECT_GT(count[6] / n, 0.08);
  EXPECT_LT(count[6] / n, 0.30);
  EXPECT_GT(count[5] / n, 0.02);
  EXPECT_LT(count[5] / n, 0.12);
  EXPECT_GT(count[11] / n, 0.20);
  EXPECT_LT(count[11] / n, 0.45);
  EXPECT_GT(count[2] / n, 0.25);
  EXPECT_LT(count[2] / n, 0.65);
  EXPECT_GT(count[9] / n, 0.005);
  EXPECT_LT(count[9] / n, 0.15);
}

TEST(SynthScene, DeterministicForASeedAndTileInvariant) {
  const Rect r{300, 200, 256, 192};
  auto evaluate = [&](const Scene& s, Rect rect) {
    Image<float> dsm(rect), albedo(rect);
    Image<std::uint8_t> labels(rect);
    s.evaluate_tile(dsm.view(), labels.view(), albedo.view());
    return std::tuple{std::move(dsm), std::move(labels), std::move(albedo)};
  };
  const Scene a(small_scene(5)), b(small_scene(5)), c(small_scene(6));
  auto [d1, l1, a1] = evaluate(a, r);
  auto [d2, l2, a2] = evaluate(b, r);
  auto [d3, l3, a3] = evaluate(c, r);
  const auto bytes = static_cast<std::size_t>(r.area()) * sizeof(float);
  EXPECT_EQ(std::memcmp(d1.data(), d2.data(), bytes), 0);
  EXPECT_EQ(std::memcmp(a1.data(), a2.data(), bytes), 0);
  EXPECT_EQ(std::memcmp(l1.data(), l2.data(), static_cast<std::size_t>(r.area())), 0);
  EXPECT_NE(std::memcmp(d1.data(), d3.data(), bytes), 0);
  // Tiles: the lower half evaluated on its own matches.
  const Rect half{r.x, r.y + 96, r.width, 96};
  auto [dh, lh, ah] = evaluate(a, half);
  for (i64 y = half.y; y < half.bottom(); ++y)
    for (i64 x = half.x; x < half.right(); ++x) {
      ASSERT_EQ(dh(x, y), d1(x, y));
      ASSERT_EQ(ah(x, y), a1(x, y));
    }
  // The raster view of the scene reads the same pixels.
  SceneRaster raster(a, SceneBand::Dsm);
  Image<float> read(r);
  raster.read(0, r, AnyView::of(read.view()));
  EXPECT_EQ(std::memcmp(read.data(), d1.data(), bytes), 0);
  EXPECT_EQ(raster.info().width, a.width());
}

TEST(SynthScene, AlbedoHasTextureAndWeakTextureAreas) {
  const Scene scene(small_scene(1));
  const Rect all{0, 0, scene.width(), scene.height()};
  Image<float> albedo(all);
  scene.evaluate_tile({}, {}, albedo.view());
  // Local standard deviation over 7x7 windows on a coarse lattice.
  int weak = 0, textured = 0, windows = 0;
  for (i64 y = 10; y + 10 < all.height; y += 25)
    for (i64 x = 10; x + 10 < all.width; x += 25) {
      double s = 0, s2 = 0;
      for (i64 v = -3; v <= 3; ++v)
        for (i64 u = -3; u <= 3; ++u) s += albedo(x + u, y + v), s2 += albedo(x + u, y + v) * albedo(x + u, y + v);
      const double sd = std::sqrt(std::max(0.0, s2 / 49 - (s / 49) * (s / 49)));
      ++windows;
      weak += sd < 0.006;
      textured += sd > 0.02;
    }
  std::printf("albedo windows: %.1f%% weak, %.1f%% textured\n", 100.0 * weak / windows, 100.0 * textured / windows);
  // Measured: 14.0% weak, 48.5% textured.
  EXPECT_GT(static_cast<double>(weak) / windows, 0.05);
  EXPECT_LT(static_cast<double>(weak) / windows, 0.30);
  EXPECT_GT(static_cast<double>(textured) / windows, 0.35);
  EXPECT_LT(static_cast<double>(textured) / windows, 0.80);
}

using testing::input_error;

TEST(SynthScene, BadOptionsAreInputErrors) {
  SceneOptions o;
  o.gsd_m = 0;
  EXPECT_THROW(Scene{o}, InputError);
  o = SceneOptions{};
  o.block_min_m = 200;
  o.block_max_m = 100;
  EXPECT_EQ(input_error([&] { o.validate(); }),
            "synthetic scene options block_min_m, block_max_m = 200, 100: must satisfy 40 <= block_min_m <= "
            "block_max_m <= 500 m");
  o = SceneOptions{};
  o.gsd_m = 0.01;
  EXPECT_EQ(input_error([&] { Scene{o}; }), "synthetic scene option gsd_m = 0.01: must lie in [0.05, 10] m");
  o = SceneOptions{};
  o.centre_lat_deg = 85;
  EXPECT_EQ(input_error([&] { o.validate(); }), "synthetic scene option centre_lat_deg = 85: must lie in (-80, 84) deg (UTM)");
}

}  // namespace
}  // namespace tessera::geometry::synth
