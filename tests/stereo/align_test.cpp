// LiDAR alignment in memory, on hand-made DSMs: a town of flat-roofed blocks
// on gentle hills, the "stereo" DSM with every building fattened by 1 m on
// its west side (the shadow-side error of stereo DSMs) and noise. Over all
// cells the fattening pulls the shift; the refinement on the LiDAR's roofs
// takes most of the pull away. Open country (no roofs) keeps the all-cells shift under auto
// and is an InputError when buildings are demanded.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "tessera/stereo/align.hpp"
#include "input_error.hpp"

namespace tessera::stereo {
namespace {

constexpr double kCell = 0.5;
constexpr i64 kSize = 400;  // 200 m
constexpr double kFattening = 1.0;  // m, on the west side of every building

geometry::DsmGrid grid() {
  geometry::DsmGrid g;
  g.zone = geometry::UtmZone{17, true};
  g.e0 = 500000.25, g.n0 = 3300199.75, g.dx = kCell, g.dy = -kCell, g.width = kSize, g.height = kSize;
  return g;
}

double hills(double e, double n) { return 20.0 + 1.5 * std::sin(e / 37.0) + 1.0 * std::cos(n / 23.0); }

// Buildings: 12 x 8 m blocks every 25 m, 6 m high, axis aligned, each
// offset so that their edges fall at every sub-cell phase.
double height(double e, double n, bool with_buildings, double fatten_west_m) {
  double h = hills(e, n);
  if (!with_buildings) return h;
  const double u = std::fmod(e - 500000.0, 25.0), v = std::fmod(n - 3300000.0, 25.0);
  const double shift = 0.37 * std::floor((e - 500000.0) / 25.0) + 0.23 * std::floor((n - 3300000.0) / 25.0);
  const double u0 = 5.0 + std::fmod(shift, 1.0), v0 = 6.0 + std::fmod(1.7 * shift, 1.0);
  if (u >= u0 - fatten_west_m && u < u0 + 12.0 && v >= v0 && v < v0 + 8.0) h += 6.0;
  return h;
}

ImageRaster<float> raster(bool with_buildings, double fatten_west_m, double dx, double dy, double dz, double noise,
                          unsigned seed, const geometry::DsmGrid& g = grid()) {
  Image<float> img(g.width, g.height);
  std::mt19937 rng(seed);
  std::normal_distribution<double> nd(0.0, 1.0);
  for (i64 j = 0; j < g.height; ++j)
    for (i64 i = 0; i < g.width; ++i)
      img(i, j) = static_cast<float>(height(g.easting(double(i)) - dx, g.northing(double(j)) - dy, with_buildings, fatten_west_m) +
                                     dz + noise * nd(rng));
  std::vector<Image<float>> bands;
  bands.push_back(std::move(img));
  return ImageRaster<float>(std::move(bands));
}

TEST(Align, RoofsDecideTheShiftWhereStereoFattensBuildings) {
  const double dx = 0.9, dy = -0.6, dz = 0.4;
  const ImageRaster<float> lidar = raster(true, 0.0, dx, dy, dz, 0.03, 1);
  const ImageRaster<float> fused = raster(true, kFattening, 0, 0, 0, 0.1, 2);
  AlignOptions o;
  o.cells = AlignCells::All;
  const AlignSummary all = align_dsms(lidar, grid(), fused, grid(), o);
  o.cells = AlignCells::Auto;
  const AlignSummary roofs = align_dsms(lidar, grid(), fused, grid(), o);
  std::printf("all cells: %s\nauto: %s\n", all.brief().c_str(), roofs.brief().c_str());
  EXPECT_EQ(all.cells, "all");
  EXPECT_GT(std::abs(all.dx - dx), 0.2);  // the fattening's pull (measured 0.30 m)
  EXPECT_EQ(roofs.cells, "buildings");
  // Measured 0.097 m: without fattening both give 0.05 m (a tenth of a cell,
  // the whole-cell quadratic's locking); the roof pick, made at a shift a
  // fraction of a cell off, keeps a little of the fattened edge.
  EXPECT_LT(std::abs(roofs.dx - dx), 0.4 * std::abs(all.dx - dx));
  EXPECT_NEAR(roofs.dx, dx, 0.12);
  EXPECT_NEAR(roofs.dy, dy, 0.06);
  EXPECT_NEAR(roofs.dz, dz, 0.03);
  EXPECT_NEAR(roofs.all_cells_dx, all.dx, 0.05);  // reported beside
}

// A LiDAR on its own grid (0.5 m cells) against a fused DSM on a finer one
// (0.3 m, another origin): the LiDAR is resampled onto the fused lattice once
// and the search runs there. Over all cells the shift comes back as on one
// grid (measured within 0.011 m); the roof refinement, whose roof cells are
// picked on the resampled (blurred-edged) LiDAR, is pulled by about 0.1 m
// (measured 0.092 and 0.102 m): a known weakness of the roof pick, bounded
// here so that it cannot grow unseen.
TEST(Align, LidarOnACoarserGridOfAnotherOrigin) {
  geometry::DsmGrid fine = grid();
  fine.dx = 0.3, fine.dy = -0.3, fine.e0 = 500020.15, fine.n0 = 3300179.85, fine.width = fine.height = 500;  // 150 m inside
  const double dx = -0.7, dy = 0.45, dz = -0.6;
  const ImageRaster<float> lidar = raster(true, 0.0, dx, dy, dz, 0.03, 5);  // 0.5 m cells
  const ImageRaster<float> fused = raster(true, 0.0, 0, 0, 0, 0.05, 6, fine);
  AlignOptions o;
  const AlignSummary s = align_dsms(lidar, grid(), fused, fine, o);
  std::printf("0.5 m LiDAR against a 0.3 m fused DSM: %s\n", s.brief().c_str());
  EXPECT_NEAR(s.all_cells_dx, dx, 0.03);
  EXPECT_NEAR(s.all_cells_dy, dy, 0.03);
  EXPECT_EQ(s.cells, "buildings");
  EXPECT_NEAR(s.dx, dx, 0.15);
  EXPECT_NEAR(s.dy, dy, 0.15);
  EXPECT_NEAR(s.dz, dz, 0.03);
}

TEST(Align, OpenCountryKeepsAllCellsAndBuildingsOnlyIsAnError) {
  const ImageRaster<float> lidar = raster(false, 0.0, 1.2, 0.7, -0.5, 0.03, 3);
  const ImageRaster<float> fused = raster(false, 0.0, 0, 0, 0, 0.05, 4);
  AlignOptions o;
  const AlignSummary s = align_dsms(lidar, grid(), fused, grid(), o);
  std::printf("%s\n", s.brief().c_str());
  EXPECT_EQ(s.cells, "all");
  EXPECT_EQ(s.building_samples, 0);
  EXPECT_NEAR(s.dx, 1.2, 0.1);
  EXPECT_NEAR(s.dy, 0.7, 0.1);
  EXPECT_NEAR(s.dz, -0.5, 0.02);
  o.cells = AlignCells::Buildings;
  EXPECT_NE(testing::input_error([&] { align_dsms(lidar, grid(), fused, grid(), o); }).find("roof cells"),
            std::string::npos);
  EXPECT_NE(testing::input_error([] { parse_align_cells("roofs"); }).find("auto, all or buildings"), std::string::npos);
}

}  // namespace
}  // namespace tessera::stereo
