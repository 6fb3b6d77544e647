// geometry/ray_march.hpp on hand-made DSMs: the ray lattice (anchored to the
// image, exact for affine maps, the same bits in any tile; over fractional
// positions too), the march to the first crossing (a wall, a surface below the
// ray, the same bits for any DSM window) and its report of gaps (no data below
// the surface around, not above it).
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <vector>

#include "tessera/geometry/ray_march.hpp"
#include "tessera/geometry/synth/random.hpp"
#include "hand_made_dsm.hpp"

namespace tessera::geometry {
namespace {

using synth::hash_uniform;
using synth::Rng;

using testing::hand_made_dsm;

TEST(RayMarch, RayLatticeNodesAreAnchoredToTheImage) {
  EXPECT_EQ(RayLattice<>::nodes(13, 20, 100), (std::vector<double>{8, 16, 24, 32}));
  EXPECT_EQ(RayLattice<>::nodes(16, 8, 100), (std::vector<double>{16, 24}));
  EXPECT_EQ(RayLattice<>::nodes(96, 4, 100), (std::vector<double>{96, 99}));  // the last column is a node
  EXPECT_EQ(RayLattice<>::nodes(0, 1, 1), (std::vector<double>{0}));

  // An affine pixel-to-ray map is interpolated exactly, and its steps are its gradient.
  const auto affine = [](double x, double y) { return Eigen::Vector4d(3 + 0.5 * x - 0.1 * y, 7 + 0.2 * x + 0.6 * y, x, y); };
  const Rect tile{13, 5, 20, 30};
  const RayLattice<> lattice(tile, 100, 100, affine);
  for (i64 y = tile.y; y < tile.bottom(); ++y)
    for (i64 x = tile.x; x < tile.right(); ++x) {
      const PixelRay<> r = lattice.ray(lattice.locate_x(x), lattice.locate_y(y));
      EXPECT_LT((r.cells - affine(static_cast<double>(x), static_cast<double>(y))).norm(), 1e-12) << x << ", " << y;
      EXPECT_LT((r.step_x - Eigen::Vector2d(0.5, 0.2)).norm(), 1e-12);
      EXPECT_LT((r.step_y - Eigen::Vector2d(-0.1, 0.6)).norm(), 1e-12);
    }

  // Any tile interpolates a curved map exactly as the whole image does.
  const auto curved = [](double x, double y) {
    return Eigen::Vector4d(std::sin(0.01 * x) * 50 + y, std::cos(0.013 * y) * 40 + 0.3 * x, 0.001 * x * y, x - y);
  };
  const RayLattice<> whole(Rect{0, 0, 61, 47}, 61, 47, curved);
  for (const Rect& t : {Rect{0, 0, 20, 20}, Rect{13, 9, 17, 23}, Rect{40, 30, 21, 17}, Rect{60, 46, 1, 1}}) {
    const RayLattice<> part(t, 61, 47, curved);
    for (i64 y = t.y; y < t.bottom(); ++y)
      for (i64 x = t.x; x < t.right(); ++x) {
        const PixelRay<> a = part.ray(part.locate_x(x), part.locate_y(y));
        const PixelRay<> b = whole.ray(whole.locate_x(x), whole.locate_y(y));
        ASSERT_TRUE(a.cells == b.cells && a.step_x == b.step_x && a.step_y == b.step_y) << x << ", " << y;
      }
  }
}

TEST(RayMarch, MarchStopsAtTheFirstWallOnTheRay) {
  // Flat ground at 0 m, a 20 m building over cells x in [30, 40).
  const auto heights = [](i64 x, i64) { return x >= 30 && x < 40 ? 20.0 : 0.0; };
  const Image<float> dsm = hand_made_dsm(Rect{0, 0, 64, 64}, heights);
  const BlockMax blocks(dsm.view());
  // From (10, 32) at 30 m down to (50, 32) at -1 m: the bilinear wall rises
  // from 0 at x = 29 to 20 m at x = 30, where 30 - 31 s = 20 (10 + 40 s - 29).
  const Eigen::Vector4d ray(10, 32, 50, 32);
  const SurfaceHit hit = march_to_surface(ray, DsmSurface{dsm.view()}, blocks, 30.0, 31.0);
  const double s = 410.0 / 831.0;
  EXPECT_NEAR(hit.s, s, 1e-5);
  EXPECT_NEAR(hit.cx, 10 + 40 * s, 1e-4);
  EXPECT_EQ(hit.cy, 32.0);
  EXPECT_NEAR(hit.h, 30 - 31 * s, 1e-4);

  // The same DSM in a window that starts elsewhere (other blocks, other
  // skips) gives the same bits.
  const Image<float> shifted = hand_made_dsm(Rect{-5, -3, 77, 70}, heights);
  const SurfaceHit again = march_to_surface(ray, DsmSurface{shifted.view()}, BlockMax(shifted.view()), 30.0, 31.0);
  EXPECT_EQ(again.s, hit.s);

  // A ray over a surface below its bottom ends at its bottom point.
  const Image<float> low = hand_made_dsm(Rect{0, 0, 64, 64}, [](i64, i64) { return -5.0; });
  const SurfaceHit through = march_to_surface(ray, DsmSurface{low.view()}, BlockMax(low.view()), 30.0, 31.0);
  EXPECT_EQ(through.s, 1.0);
  EXPECT_EQ(through.cx, 50.0);
  EXPECT_EQ(through.h, -1.0);
}

TEST(RayMarch, MarchIsIndependentOfTheDsmWindow) {
  // A rough random DSM (0 to 30 m); many random rays; the hit is the same bits
  // in a window of another origin.
  const auto heights = [](i64 x, i64 y) { return 30.0 * hash_uniform(5, x, y) * hash_uniform(6, x / 7, y / 5); };
  const Image<float> a = hand_made_dsm(Rect{0, 0, 120, 120}, heights);
  const Image<float> b = hand_made_dsm(Rect{-3, -11, 130, 140}, heights);
  const BlockMax blocks_a(a.view()), blocks_b(b.view());
  Rng rng(17);
  for (int i = 0; i < 300; ++i) {
    const Eigen::Vector4d ray(rng.uniform(10, 110), rng.uniform(10, 110), rng.uniform(10, 110), rng.uniform(10, 110));
    const SurfaceHit ha = march_to_surface(ray, DsmSurface{a.view()}, blocks_a, 31.0, 33.0);
    const SurfaceHit hb = march_to_surface(ray, DsmSurface{b.view()}, blocks_b, 31.0, 33.0);
    ASSERT_EQ(ha.s, hb.s) << i;
    if (ha.s < 1) {
      EXPECT_NEAR(ha.h, DsmSurface{a.view()}(ha.cx, ha.cy), 0.05) << i;  // on the surface
    }
  }

  // Low ground with a few tall blocks: most of a ray's walk is skipped, and
  // where a skip or the start lands depends on the window (its blocks'
  // origin; a tower outside the rays' reach raises one window's highest
  // surface and so its start). The hits are the same bits, every value.
  const auto city = [](i64 x, i64 y) {
    const double ground = 2.0 * hash_uniform(7, x, y);
    const bool roof = hash_uniform(8, x / 9, y / 9) < 0.15;
    return x >= 125 ? 80.0 : roof ? ground + 25.0 * hash_uniform(9, x / 9, y / 9) : ground;
  };
  const Image<float> near = hand_made_dsm(Rect{0, 0, 120, 120}, city);
  const Image<float> wide = hand_made_dsm(Rect{-5, -13, 132, 145}, city);
  const Image<float> odd = hand_made_dsm(Rect{3, 6, 114, 110}, city);
  const BlockMax blocks_near(near.view()), blocks_wide(wide.view()), blocks_odd(odd.view());
  ASSERT_GT(blocks_wide.highest(), blocks_near.highest());
  int met = 0;
  for (int i = 0; i < 2000; ++i) {
    const Eigen::Vector4d ray(rng.uniform(10, 110), rng.uniform(10, 110), rng.uniform(10, 110), rng.uniform(10, 110));
    const double h_top = rng.uniform(30, 60);
    const SurfaceHit hn = march_to_surface(ray, DsmSurface{near.view()}, blocks_near, h_top, h_top + 5);
    const SurfaceHit hw = march_to_surface(ray, DsmSurface{wide.view()}, blocks_wide, h_top, h_top + 5);
    const SurfaceHit ho = march_to_surface(ray, DsmSurface{odd.view()}, blocks_odd, h_top, h_top + 5);
    ASSERT_TRUE(hn.s == hw.s && hn.cx == hw.cx && hn.cy == hw.cy && hn.h == hw.h) << i;
    ASSERT_TRUE(hn.s == ho.s && hn.cx == ho.cx && hn.cy == ho.cy && hn.h == ho.h) << i;
    met += hn.met();
  }
  EXPECT_GT(met, 1900);  // the rays end below the ground: nearly all meet it
}

TEST(RayMarch, LatticeOverFractionalPositionsIsTheSameForAnyBox) {
  EXPECT_EQ(RayLattice<>::nodes_covering(13.2, 20.5), (std::vector<double>{8, 16, 24}));
  EXPECT_EQ(RayLattice<>::nodes_covering(-3.0, -3.0), (std::vector<double>{-8, 0}));
  EXPECT_EQ(RayLattice<>::nodes_covering(16.0, 16.0), (std::vector<double>{16, 24}));
  // Six values per node; any box holding a position interpolates it alike.
  using Node = Eigen::Matrix<double, 6, 1>;
  const auto curved = [](double x, double y) {
    Node n;
    n << std::sin(0.01 * x) * 50 + y, std::cos(0.013 * y) * 40 + 0.3 * x, 0.001 * x * y, x - y, 0.001 * x * x, -y;
    return n;
  };
  const RayLattice<6> big(RayLattice<6>::nodes_covering(-20, 300), RayLattice<6>::nodes_covering(-5, 200), curved);
  Rng rng(3);
  for (int i = 0; i < 200; ++i) {
    const double x = rng.uniform(0, 250), y = rng.uniform(0, 150);
    const RayLattice<6> small(RayLattice<6>::nodes_covering(x - rng.uniform(0, 20), x + rng.uniform(0, 20)),
                              RayLattice<6>::nodes_covering(y - rng.uniform(0, 20), y + rng.uniform(0, 20)), curved);
    const PixelRay<6> a = small.ray(small.locate_x(x), small.locate_y(y));
    const PixelRay<6> b = big.ray(big.locate_x(x), big.locate_y(y));
    ASSERT_TRUE(a.cells == b.cells) << x << ", " << y;
    EXPECT_LT((a.cells - curved(x, y)).norm(), 0.5);  // bilinear between nodes 8 apart
  }
  // A position on a node at the top of a box is interpolated in the cell
  // that starts there, as in any larger box: the same ray and the same steps.
  EXPECT_EQ(RayLattice<>::nodes_covering(13.0, 16.0), (std::vector<double>{8, 16, 24}));
  for (const double x : {16.0, 64.0, 120.0}) {
    const RayLattice<6> edge(RayLattice<6>::nodes_covering(x - 13, x), RayLattice<6>::nodes_covering(x - 5, x), curved);
    const PixelRay<6> a = edge.ray(edge.locate_x(x), edge.locate_y(x));
    const PixelRay<6> b = big.ray(big.locate_x(x), big.locate_y(x));
    EXPECT_TRUE(a.cells == b.cells && a.step_x == b.step_x && a.step_y == b.step_y) << x;
  }
}

TEST(RayMarch, NoDataBelowTheSurfaceAroundIsAGapAndAboveItIsNot) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const Eigen::Vector4d ray(10, 32, 50, 32);  // 30 m at x = 10 down to -1 m at x = 50
  // A 20 m building over x in [18, 28) on flat ground at 0 m, with no data
  // over x in [20, 24): the ray passes over the roof's first cells, and
  // reaches roof height (s = 10 / 31, x = 22.9) inside the hole: a gap; it
  // goes on through the hole to the roof beyond it.
  auto building = [&](bool hole) {
    return hand_made_dsm(Rect{0, 0, 64, 64}, [=](i64 x, i64) {
      if (hole && x >= 20 && x < 24) return nan;
      return x >= 18 && x < 28 ? 20.0 : 0.0;
    });
  };
  const Image<float> holed = building(true), whole = building(false);
  const SurfaceHit through = march_to_surface(ray, DsmSurface{holed.view()}, BlockMax(holed.view()), 30.0, 31.0);
  EXPECT_TRUE(through.gap);
  EXPECT_TRUE(through.met());
  EXPECT_NEAR(through.h, 20.0, 1.5);
  const SurfaceHit roof = march_to_surface(ray, DsmSurface{whole.view()}, BlockMax(whole.view()), 30.0, 31.0);
  EXPECT_FALSE(roof.gap);
  EXPECT_NEAR(roof.s, 10.0 / 31.0, 1e-4);

  // No data high above every valid cell around is no gap: a hole in flat
  // ground crossed at 15 m, and a ray coming in over the DSM's edge (cells
  // beyond it are NaN, as the engine fills them) at 30 m.
  const Image<float> ground = hand_made_dsm(Rect{-20, 0, 84, 64}, [&](i64 x, i64) {
    return x < 0 || (x >= 20 && x < 24) ? nan : 0.0;
  });
  const Eigen::Vector4d from_beyond(-15, 32, 50, 32);
  for (const Eigen::Vector4d& r : {ray, from_beyond}) {
    const SurfaceHit hit = march_to_surface(r, DsmSurface{ground.view()}, BlockMax(ground.view()), 30.0, 31.0);
    EXPECT_FALSE(hit.gap);
    EXPECT_TRUE(hit.met());
    EXPECT_NEAR(hit.h, 0.0, 1e-3);
  }
}

}  // namespace
}  // namespace tessera::geometry
