// fill_small_holes() (dsm_holes.hpp): which holes are filled (fewer than
// max_cells cells, not touching the edge), with what (inverse-distance mean
// of the hole's border), and the same result for every tile size.
#include "tessera/stereo/dsm_holes.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>

#include "tessera/core/error.hpp"

namespace tessera::stereo {
namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

ImageRaster<float> filled(const ImageRaster<float>& in, i64 max_cells, i64 tile, int threads, HoleFillSummary* s = nullptr) {
  const RasterInfo info = in.info();
  ImageRaster<float> out(info.width, info.height, 1);
  StreamOptions so;
  so.tile_width = so.tile_height = tile;
  so.threads = threads;
  const HoleFillSummary r = fill_small_holes(in, out, max_cells, so);
  if (s) *s = r;
  return out;
}

TEST(DsmHoles, FillsSmallInteriorHolesOnly) {
  ImageRaster<float> in(60, 40, 1, 7.0f);
  Image<float>& b = in.band(0);
  b(10, 10) = kNaN;                                      // 1 cell
  for (i64 x = 20; x < 23; ++x) b(x, 5) = kNaN;          // 3 cells
  for (i64 y = 20; y < 30; ++y)                          // 100 cells: too large
    for (i64 x = 30; x < 40; ++x) b(x, y) = kNaN;
  b(0, 30) = kNaN;                                       // touches the edge
  b(45, 20) = kNaN;                                      // on a slope: between its neighbours
  b(44, 20) = 1.0f, b(46, 20) = 3.0f, b(45, 19) = 2.0f, b(45, 21) = 2.0f;
  HoleFillSummary s;
  const ImageRaster<float> out = filled(in, 10, 500, 1, &s);
  const Image<float>& o = out.band(0);
  EXPECT_EQ(o(10, 10), 7.0f);
  EXPECT_EQ(o(21, 5), 7.0f);
  EXPECT_TRUE(std::isnan(o(35, 25)));
  EXPECT_TRUE(std::isnan(o(0, 30)));
  EXPECT_FLOAT_EQ(o(45, 20), 2.0f);
  EXPECT_EQ(s.holes, 3);
  EXPECT_EQ(s.cells, 5);
  EXPECT_EQ(o(5, 5), 7.0f);  // valid cells are copied
  // Every tile size and thread count gives the same bits.
  for (const i64 tile : {16, 23, 64}) {
    HoleFillSummary t;
    const ImageRaster<float> other = filled(in, 10, tile, 2, &t);
    EXPECT_EQ(std::memcmp(other.band(0).data(), o.data(), sizeof(float) * 60 * 40), 0) << tile;
    EXPECT_EQ(t.holes, s.holes);
    EXPECT_EQ(t.cells, s.cells);
  }
  EXPECT_THROW(filled(in, 0, 500, 1), InputError);
}

}  // namespace
}  // namespace tessera::stereo
