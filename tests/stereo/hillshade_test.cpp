// hillshade() (hillshade.hpp): the Lambertian shade of planes under the sun
// at azimuth 315, elevation 45 (flat: sin 45; facing the sun: 1; facing away
// beyond the grazing angle: 0), NaN next to missing cells, and the same for
// every tile size.
#include "tessera/stereo/hillshade.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>

namespace tessera::stereo {
namespace {

ImageRaster<float> shade_of(const ImageRaster<float>& heights, double cell, i64 tile) {
  ImageRaster<float> out(heights.info().width, heights.info().height, 1);
  StreamOptions so;
  so.tile_width = so.tile_height = tile;
  hillshade(heights, cell, -cell, out, so);
  return out;
}

TEST(Hillshade, PlanesUnderTheNorthWestSun) {
  // Slope 1 rising to the east (x is east): the normal
  // (-1, 0, 1)/sqrt 2 against the sun (-1/2, 1/2, 1/sqrt 2): (1/2 + 1/sqrt 2)/sqrt 2.
  ImageRaster<float> east(40, 30, 1);
  for (i64 y = 0; y < 30; ++y)
    for (i64 x = 0; x < 40; ++x) east.band(0)(x, y) = static_cast<float>(x);  // 1 m cells
  const ImageRaster<float> s = shade_of(east, 1.0, 500);
  EXPECT_NEAR(s.band(0)(20, 15), (0.5 + std::sqrt(0.5)) / std::sqrt(2.0), 1e-6);
  EXPECT_TRUE(std::isnan(s.band(0)(0, 15)));  // its west neighbour lies outside
  // Flat ground: sin 45 degrees.
  ImageRaster<float> flat(20, 20, 1, 7.0f);
  EXPECT_NEAR(shade_of(flat, 0.5, 500).band(0)(10, 10), std::sqrt(0.5), 1e-6);
  // Facing south-east, away from the sun, steeper than 45 degrees: 0.
  ImageRaster<float> away(20, 20, 1);
  for (i64 y = 0; y < 20; ++y)
    for (i64 x = 0; x < 20; ++x) away.band(0)(x, y) = static_cast<float>(-2.0 * (double(x) + double(y)));  // rising to the north-west
  EXPECT_EQ(shade_of(away, 1.0, 500).band(0)(10, 10), 0.0f);
  // A missing cell darkens its four neighbours to NaN, and tiles change nothing.
  east.band(0)(10, 10) = std::numeric_limits<float>::quiet_NaN();
  const ImageRaster<float> a = shade_of(east, 1.0, 500), b = shade_of(east, 1.0, 7);
  EXPECT_TRUE(std::isnan(a.band(0)(11, 10)));
  EXPECT_TRUE(std::isnan(a.band(0)(10, 9)));
  EXPECT_FALSE(std::isnan(a.band(0)(12, 10)));
  EXPECT_EQ(std::memcmp(a.band(0).data(), b.band(0).data(), sizeof(float) * 40 * 30), 0);
}

}  // namespace
}  // namespace tessera::stereo
