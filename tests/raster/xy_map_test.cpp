// Map averaging (stitched per-tile homographies, overlap means, feathered
// seams) and map inversion (accuracy, coverage, tile invariance).
#include "tessera/raster/xy_map.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>

#include "tessera/core/error.hpp"
#include "tessera/core/raster_source.hpp"

using namespace tessera;
using namespace tessera::raster;

namespace {

// A mild projective map like a tile rectification: rotation, scale, shear,
// translation and a small perspective term.
Homography base_homography() {
  const double c = std::cos(0.12), s = std::sin(0.12);
  return {1.03 * c, -s + 0.05, 37.0, 1.03 * s, c, -12.0, 2e-5, -1e-5, 1.0};
}

std::array<double, 2> apply(const Homography& H, double x, double y) {
  const double w = H[6] * x + H[7] * y + H[8];
  return {(H[0] * x + H[1] * y + H[2]) / w, (H[3] * x + H[4] * y + H[5]) / w};
}

// A 3 x 3 grid of overlapping tiles over a frame, each with its own small
// error (as independently estimated tile homographies have).
std::vector<TileMapPiece> tile_pieces() {
  std::vector<TileMapPiece> pieces;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) {
      Homography H = base_homography();
      H[2] += 0.3 * std::sin(1.7 * r + 2.3 * c);
      H[5] += 0.3 * std::cos(0.9 * r + 1.1 * c);
      H[1] += 1e-3 * (r - c);
      pieces.push_back({Rect{c * 90, r * 80, 120, 110}, H});
    }
  return pieces;
}

std::vector<Image<float>> stitched(const std::vector<TileMapPiece>& pieces, const MapAveragingOptions& opt,
                                   i64 w, i64 h, MapAveragingSummary* summary = nullptr) {
  ImageRaster<float> out(w, h, 2, 0.0f);
  const MapAveragingSummary s = average_tile_maps(pieces, out, opt);
  if (summary) *summary = s;
  std::vector<Image<float>> bands;
  bands.push_back(std::move(out.band(0)));
  bands.push_back(std::move(out.band(1)));
  return bands;
}

// Largest |second difference| of the map along rows and columns inside the
// covered area: zero-ish for one smooth homography, large at a seam jump.
double max_second_difference(const std::vector<Image<float>>& m) {
  double worst = 0;
  for (const auto& band : m)
    for (i64 y = 1; y + 1 < band.height(); ++y)
      for (i64 x = 1; x + 1 < band.width(); ++x) {
        const double c = band(x, y);
        const double h = band(x - 1, y) - 2 * c + band(x + 1, y);
        const double v = band(x, y - 1) - 2 * c + band(x, y + 1);
        if (std::isfinite(h)) worst = std::max(worst, std::abs(h));
        if (std::isfinite(v)) worst = std::max(worst, std::abs(v));
      }
  return worst;
}

// Forward map of a smooth bent rotation: rectified (400 x 300) -> unrectified.
std::vector<Image<float>> bent_forward_map(i64 w, i64 h, double bend) {
  std::vector<Image<float>> m;
  m.emplace_back(w, h);
  m.emplace_back(w, h);
  const double c = std::cos(0.4), s = std::sin(0.4);
  for (i64 y = 0; y < h; ++y)
    for (i64 x = 0; x < w; ++x) {
      m[0](x, y) = static_cast<float>(c * x - s * y + 150 + bend * std::sin(0.02 * y) + 0.1 * (x - 200) * 0.01 * y);
      m[1](x, y) = static_cast<float>(s * x + c * y + 10 + bend * std::cos(0.015 * x));
    }
  return m;
}

struct Inverted {
  std::vector<Image<float>> g;
  MapInversionSummary summary;
};

Inverted invert(const std::vector<Image<float>>& fwd, i64 inv_w, i64 inv_h, i64 tile, int threads) {
  std::vector<Image<float>> copy;
  copy.push_back(fwd[0].clone());
  copy.push_back(fwd[1].clone());
  ImageRaster<float> forward(std::move(copy));
  ImageRaster<float> inverse(inv_w, inv_h, 2, 0.0f);
  MapInversionOptions opt;
  opt.block = 32;
  opt.stream.tile_width = tile;
  opt.stream.tile_height = tile * 3 / 4;
  opt.stream.threads = threads;
  Inverted r;
  r.summary = invert_map(forward, inverse, opt);
  r.g.push_back(std::move(inverse.band(0)));
  r.g.push_back(std::move(inverse.band(1)));
  return r;
}

double round_trip_error(const std::vector<Image<float>>& fwd, const std::vector<Image<float>>& inv, i64* checked) {
  double worst = 0;
  *checked = 0;
  for (i64 y = 0; y < inv[0].height(); ++y)
    for (i64 x = 0; x < inv[0].width(); ++x) {
      if (std::isnan(inv[0](x, y))) continue;
      const auto q = sample_map_bilinear(fwd[0].cview(), fwd[1].cview(), inv[0](x, y), inv[1](x, y));
      if (std::isnan(q[0])) continue;  // G on the last column/row: touches outside at float rounding
      ++*checked;
      worst = std::max(worst, std::hypot(q[0] - double(x), q[1] - double(y)));
    }
  return worst;
}

bool bit_identical(const Image<float>& a, const Image<float>& b) {
  return a.rect() == b.rect() &&
         std::memcmp(a.data(), b.data(), sizeof(float) * static_cast<std::size_t>(a.rect().area())) == 0;
}

}  // namespace

TEST(MapAveraging, UniformOverlapIsTheMeanAndUncoveredIsNan) {
  const auto pieces = tile_pieces();
  MapAveragingOptions opt;
  opt.stream.tile_width = 64;
  opt.stream.tile_height = 50;
  MapAveragingSummary s;
  const auto m = stitched(pieces, opt, 330, 300, &s);
  EXPECT_EQ(s.pieces, 9);
  EXPECT_EQ(s.max_overlap, 4);
  // Covered: x < 300, y < 270.
  EXPECT_EQ(s.covered_pixels, 300 * 270);
  EXPECT_EQ(s.uncovered_pixels, 330 * 300 - 300 * 270);
  EXPECT_TRUE(std::isnan(m[0](310, 10)) && std::isnan(m[1](10, 280)));
  // Only tile (0, 0) covers (10, 10); tiles 0 and 1 cover (100, 10).
  const auto a = apply(pieces[0].H, 10, 10);
  EXPECT_NEAR(m[0](10, 10), a[0], 1e-4);
  EXPECT_NEAR(m[1](10, 10), a[1], 1e-4);
  const auto p0 = apply(pieces[0].H, 100, 10), p1 = apply(pieces[1].H, 100, 10);
  EXPECT_NEAR(m[0](100, 10), (p0[0] + p1[0]) / 2, 1e-4);
  EXPECT_NEAR(m[1](100, 10), (p0[1] + p1[1]) / 2, 1e-4);
  // Four tiles meet at (100, 90).
  double mx = 0;
  for (int k : {0, 1, 3, 4}) mx += apply(pieces[k].H, 100, 90)[0] / 4;
  EXPECT_NEAR(m[0](100, 90), mx, 1e-4);
}

TEST(MapAveraging, FeatheringSmoothsSeamsAndResultIgnoresTiling) {
  const auto pieces = tile_pieces();
  MapAveragingOptions uniform;
  MapAveragingOptions feather;
  feather.weight = MapWeight::Feather;
  const auto mu = stitched(pieces, uniform, 300, 270);
  const auto mf = stitched(pieces, feather, 300, 270);
  // One homography alone: the curvature of the perspective term only.
  const auto single = stitched({TileMapPiece{Rect{0, 0, 300, 270}, base_homography()}}, uniform, 300, 270);
  const double d_single = max_second_difference(single), d_uniform = max_second_difference(mu),
               d_feather = max_second_difference(mf);
  std::printf("  max second difference: single %.3g, uniform %.3g, feather %.3g\n", d_single, d_uniform, d_feather);
  // Measured: single 9.2e-5 (float32 rounding), uniform 0.34, feather 0.011.
  EXPECT_LT(d_single, 2e-4);
  EXPECT_GT(d_uniform, 0.1);
  EXPECT_LT(d_uniform, 0.6);
  EXPECT_LT(d_feather, d_uniform / 5);
  EXPECT_GT(d_feather, 3e-3);
  EXPECT_LT(d_feather, 0.04);
  // Same map for another tiling and thread count.
  MapAveragingOptions other = feather;
  other.stream.tile_width = 37;
  other.stream.tile_height = 300;
  other.stream.threads = 1;
  const auto mf2 = stitched(pieces, other, 300, 270);
  EXPECT_TRUE(bit_identical(mf[0], mf2[0]) && bit_identical(mf[1], mf2[1]));
}

TEST(MapInversion, ForwardOfInverseIsIdentityOnSmoothMaps) {
  const auto fwd = bent_forward_map(400, 300, 4.0);
  const Inverted r = invert(fwd, 560, 460, 64, 2);
  i64 checked = 0;
  const double err = round_trip_error(fwd, r.g, &checked);
  std::printf("  inversion: %lld pixels, forward(inverse(q)) max error %.3g px\n",
              static_cast<long long>(checked), err);
  EXPECT_LT(err, 0.01);  // measured 2.6e-5 px
  EXPECT_GT(checked, 100000);
  EXPECT_EQ(r.summary.inverted_pixels + r.summary.uncovered_pixels, 560 * 460);
  // inverse(forward(p)) = p at pixel centres that land on integer positions
  // is not available in general; check the other way on a sample of p:
  // G evaluated bilinearly at F(p) gives p back.
  double worst = 0;
  i64 sampled = 0;
  for (i64 y = 5; y < 295; y += 7)
    for (i64 x = 5; x < 395; x += 11) {
      const double qx = fwd[0](x, y), qy = fwd[1](x, y);
      if (qx < 1 || qy < 1 || qx > 558 || qy > 458) continue;  // F(p) off the inverse grid
      ++sampled;
      const auto p = sample_map_bilinear(r.g[0].cview(), r.g[1].cview(), qx, qy);
      ASSERT_FALSE(std::isnan(p[0])) << x << "," << y;
      worst = std::max(worst, std::hypot(p[0] - double(x), p[1] - double(y)));
    }
  std::printf("  inverse(forward(p)) max error %.3g px over %lld samples\n", worst, static_cast<long long>(sampled));
  EXPECT_GT(sampled, 1000);
  EXPECT_LT(worst, 0.05);  // measured 4.3e-4 px
}

TEST(MapInversion, CoverageMatchesTheImageAreaOfAnAffineMap) {
  // Pure affine forward map: the covered area is |det A| (w - 1)(h - 1).
  std::vector<Image<float>> fwd;
  fwd.emplace_back(300, 200);
  fwd.emplace_back(300, 200);
  const double a = 0.9, b = 0.3, c = -0.25, d = 1.1;
  for (i64 y = 0; y < 200; ++y)
    for (i64 x = 0; x < 300; ++x) {
      fwd[0](x, y) = static_cast<float>(a * x + b * y + 20.25);
      fwd[1](x, y) = static_cast<float>(c * x + d * y + 90.5);
    }
  const Inverted r = invert(fwd, 400, 330, 50, 2);
  const double area = std::abs(a * d - b * c) * 299 * 199;
  EXPECT_NEAR(static_cast<double>(r.summary.inverted_pixels), area, area * 0.005);
}

TEST(MapInversion, BitIdenticalAcrossTilingsAndThreads) {
  const auto fwd = bent_forward_map(400, 300, 4.0);
  const Inverted a = invert(fwd, 560, 460, 64, 2);
  const Inverted b = invert(fwd, 560, 460, 200, 1);
  const Inverted c = invert(fwd, 560, 460, 17, 2);
  EXPECT_TRUE(bit_identical(a.g[0], b.g[0]) && bit_identical(a.g[1], b.g[1]));
  EXPECT_TRUE(bit_identical(a.g[0], c.g[0]) && bit_identical(a.g[1], c.g[1]));
}

TEST(MapAveragingThenInversion, StitchedTileMapsRoundTrip) {
  MapAveragingOptions feather;
  feather.weight = MapWeight::Feather;
  const auto m = stitched(tile_pieces(), feather, 300, 270);
  const Inverted r = invert(m, 380, 340, 100, 2);
  i64 checked = 0;
  const double err = round_trip_error(m, r.g, &checked);
  EXPECT_LT(err, 0.01);
  EXPECT_GT(checked, 60000);
}

TEST(XyMaps, ClearErrors) {
  ImageRaster<float> one_band(10, 10, 1, 0.0f), two(10, 10, 2, 0.0f);
  ImageRaster<std::uint16_t> ints(10, 10, 2, 0);
  EXPECT_THROW(average_tile_maps({}, one_band), InputError);
  EXPECT_THROW(average_tile_maps({}, ints), InputError);
  EXPECT_THROW(average_tile_maps({TileMapPiece{Rect{0, 0, 0, 5}, base_homography()}}, two), InputError);
  Homography bad = base_homography();
  bad[4] = std::numeric_limits<double>::infinity();
  EXPECT_THROW(average_tile_maps({TileMapPiece{Rect{0, 0, 5, 5}, bad}}, two), InputError);
  EXPECT_THROW(invert_map(one_band, two), InputError);
  MapInversionOptions opt;
  opt.block = 2;
  EXPECT_THROW(invert_map(two, two, opt), InputError);
}
