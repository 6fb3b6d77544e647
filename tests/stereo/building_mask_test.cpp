// Building masks: on hand-made DSMs (a flat-roofed and a gable-roofed house
// and a dome-shaped tree on sloping ground) the houses are masked whole and
// the tree not at all; on a synthetic scene the mask meets the scene's
// building labels (IoU); the streamed mask is the same for every tile size
// and thread count; bad options are InputErrors naming them.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <vector>

#include "tessera/geometry/synth/scene.hpp"
#include "tessera/stereo/building_mask.hpp"
#include "input_error.hpp"

namespace tessera::stereo {
namespace {

constexpr double kCell = 0.3;

TEST(BuildingMask, HousesInWholeTreesNot) {
  // 120 x 120 cells (36 m), ground sloping 3% east, 20 m high.
  Image<float> dsm(120, 120);
  Image<std::uint8_t> truth(120, 120, 0);  // 1 house, 2 tree
  for (i64 y = 0; y < 120; ++y)
    for (i64 x = 0; x < 120; ++x) {
      const double e = double(x) * kCell, n = -double(y) * kCell;
      double h = 20.0 + 0.03 * e;
      // A flat house 9 x 6 m, 6 m high.
      if (x >= 10 && x < 40 && y >= 10 && y < 30) h += 6.0, truth(x, y) = 1;
      // A gable house 12 x 9 m: eaves at 4 m, ridge along x at 7 m.
      if (x >= 60 && x < 100 && y >= 15 && y < 45) {
        const double across = std::abs(double(y) - 29.5) * kCell;  // 0 at the ridge, 4.5 m at the eaves
        h += 7.0 - 3.0 * across / 4.5, truth(x, y) = 1;
      }
      // A dome tree, radius 4 m, 9 m high at its top, crown base at 5 m.
      const double r = std::hypot(e - 9.0, n + 25.0);
      if (r < 4.0) h = std::max(h, 20.0 + 0.03 * e + 9.0 - 4.0 * (r / 4.0) * (r / 4.0)), truth(x, y) = 2;
      dsm(x, y) = static_cast<float>(h);
    }
  Image<std::uint8_t> mask(120, 120);
  const BuildingMaskCounts c = classify_buildings(dsm.cview(), kCell, {}, mask.view());
  i64 house = 0, house_hit = 0, tree = 0, tree_hit = 0, other_hit = 0;
  for (i64 y = 0; y < 120; ++y)
    for (i64 x = 0; x < 120; ++x) {
      const int t = truth(x, y);
      if (t == 1) ++house, house_hit += mask(x, y);
      else if (t == 2) ++tree, tree_hit += mask(x, y);
      else other_hit += mask(x, y);
    }
  std::printf("houses %lld/%lld, tree %lld/%lld, ground %lld cells masked\n", (long long)house_hit, (long long)house,
              (long long)tree_hit, (long long)tree, (long long)other_hit);
  EXPECT_EQ(house_hit, house);      // every roof cell, edges and corners included
  EXPECT_EQ(tree_hit, 0);
  EXPECT_EQ(other_hit, 0);
  EXPECT_EQ(c.buildings, house);
  EXPECT_EQ(c.cells, 120 * 120);
}

// The scene's DSM and labels on its grid (LAS codes: 6 building).
struct SceneRasters {
  Image<float> dsm;
  Image<std::uint8_t> labels;
};
SceneRasters scene_rasters() {
  geometry::synth::SceneOptions o;
  o.seed = 3;
  o.size_m = 240;
  const geometry::synth::Scene scene(o);
  SceneRasters r{Image<float>(scene.width(), scene.height()), Image<std::uint8_t>(scene.width(), scene.height())};
  scene.evaluate_tile(r.dsm.view(), r.labels.view(), {});
  return r;
}

TEST(BuildingMask, MeetsTheSceneBuildingsAndIgnoresTheTiling) {
  const SceneRasters s = scene_rasters();
  Image<std::uint8_t> mask(s.dsm.rect());
  classify_buildings(s.dsm.cview(), kCell, {}, mask.view());
  i64 inter = 0, uni = 0, tree_cells = 0, tree_masked = 0;
  for (i64 k = 0; k < s.dsm.rect().area(); ++k) {
    const bool t = s.labels.data()[k] == 6, m = mask.data()[k] != 0;
    inter += t && m, uni += t || m;
    if (s.labels.data()[k] == 5) ++tree_cells, tree_masked += m;
  }
  const double iou = double(inter) / double(uni);
  std::printf("building IoU %.4f over %lld cells; trees masked %.2f %%\n", iou, (long long)uni,
              100.0 * double(tree_masked) / double(tree_cells));
  EXPECT_GT(iou, 0.95);
  EXPECT_LT(double(tree_masked) / double(tree_cells), 0.02);

  // Streamed, tiles of 128 and 300 cells, 1 and 2 threads: the in-memory mask.
  std::vector<Image<float>> bands;
  Image<float> copy(s.dsm.rect());
  std::copy_n(s.dsm.data(), s.dsm.rect().area(), copy.data());
  bands.push_back(std::move(copy));
  const ImageRaster<float> source(std::move(bands));
  for (const auto& [tile, threads] : {std::pair{800, 1}, std::pair{128, 1}, std::pair{300, 2}}) {
    ImageRaster<std::uint8_t> out(s.dsm.width(), s.dsm.height(), 1);
    StreamOptions so;
    so.tile_width = so.tile_height = tile;
    so.threads = threads;
    const BuildingMaskSummary sum = write_building_mask(source, kCell, out, {}, so);
    i64 differ = 0;
    for (i64 k = 0; k < s.dsm.rect().area(); ++k) differ += out.band(0).data()[k] != mask.data()[k];
    EXPECT_EQ(differ, 0) << "tiles of " << tile;
    i64 masked = 0;
    for (i64 k = 0; k < s.dsm.rect().area(); ++k) masked += mask.data()[k];
    EXPECT_EQ(sum.counts.buildings, masked);
  }
}

TEST(BuildingMask, BadOptionsNameTheOption) {
  Image<float> dsm(10, 10, 1.0f);
  Image<std::uint8_t> mask(10, 10);
  BuildingMaskOptions o;
  o.min_height_m = 0;
  EXPECT_NE(testing::input_error([&] { classify_buildings(dsm.cview(), kCell, o, mask.view()); }).find("min_height_m"),
            std::string::npos);
  o = {};
  o.fit_window_m = 0.5;
  EXPECT_NE(testing::input_error([&] { classify_buildings(dsm.cview(), kCell, o, mask.view()); }).find("fit_window_m"),
            std::string::npos);
  Image<std::uint8_t> bigger(Rect{-1, 0, 12, 10});
  EXPECT_NE(testing::input_error([&] { classify_buildings(dsm.cview(), kCell, {}, bigger.view()); }).find("not inside"),
            std::string::npos);
}

}  // namespace
}  // namespace tessera::stereo
