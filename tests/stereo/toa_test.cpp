// Top-of-atmosphere reflectance (toa.hpp) against values computed here by
// hand from the radiometric use notes' formulas and published tables; the
// Earth-Sun distance at perihelion and aphelion; the kernel on a chip of
// two bands (fill pixels to NaN, tiles and threads give the same result);
// the errors of .IMD files that cannot be calibrated.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <string>

#include "input_error.hpp"
#include "temp_dir.hpp"
#include "tessera/core/chip_file.hpp"
#include "tessera/stereo/toa.hpp"

namespace tessera::stereo {
namespace {

std::string imd(const std::string& sat, const std::string& sun_el, const std::string& bands) {
  return bands + "BEGIN_GROUP = IMAGE_1\n\tsatId = \"" + sat +
         "\";\n\tfirstLineTime = 2016-07-04T12:00:00.000000Z;\n\tmeanSunEl = " + sun_el +
         ";\nEND_GROUP = IMAGE_1\nEND;\n";
}

const char* kTwoBands =
    "BEGIN_GROUP = BAND_G\n\tabsCalFactor = 0.01;\n\teffectiveBandwidth = 0.07;\nEND_GROUP = BAND_G\n"
    "BEGIN_GROUP = BAND_B\n\tabsCalFactor = 0.0126;\n\teffectiveBandwidth = 0.0543;\nEND_GROUP = BAND_B\n";

TEST(Toa, EarthSunDistanceAtPerihelionAndAphelion) {
  // 2016-01-03 and 2016-07-04 (days since 1970): 0.98331 and 1.01668 AU (almanac).
  EXPECT_NEAR(earth_sun_distance_au(16803.0), 0.98331, 2e-4);
  EXPECT_NEAR(earth_sun_distance_au(16986.0), 1.01668, 2e-4);
}

TEST(Toa, CoefficientsAreTheFormulaByHand) {
  const ImdMetadata m = parse_imd(imd("WV03", "60.0", kTwoBands), "hand.IMD");
  const std::vector<ReflectanceCoefficients> c = reflectance_coefficients(m);
  ASSERT_EQ(c.size(), 2u);
  // The file's band order, which is the image's.
  EXPECT_EQ(c[0].band, "G");
  EXPECT_EQ(c[1].band, "B");
  // By hand: 2016-07-04T12:00Z is Julian day 2457574.0; g = 357.529 +
  // 0.98560028 (2457574.0 - 2451545.0) deg; d = 1.00014 - 0.01671 cos g -
  // 0.00014 cos 2g; theta_s = 30 deg. WV03 green: gain 0.938, offset -4.996,
  // ESUN 1830.18; blue: 0.940, -5.809, 2004.61.
  const double g = (357.529 + 0.98560028 * (2457574.0 - 2451545.0)) * std::numbers::pi / 180.0;
  const double d = 1.00014 - 0.01671 * std::cos(g) - 0.00014 * std::cos(2 * g);
  const double cz = std::cos(30.0 * std::numbers::pi / 180.0);
  auto rho = [&](double dn, double gain, double offset, double abscal, double bw, double esun) {
    const double radiance = gain * dn * abscal / bw + offset;
    return radiance * d * d * std::numbers::pi / (esun * cz);
  };
  for (const double dn : {1.0, 400.0, 2047.0}) {
    EXPECT_NEAR(c[0].scale * dn + c[0].offset, rho(dn, 0.938, -4.996, 0.01, 0.07, 1830.18), 1e-12);
    EXPECT_NEAR(c[1].scale * dn + c[1].offset, rho(dn, 0.940, -5.809, 0.0126, 0.0543, 2004.61), 1e-12);
  }
  // WorldView-2 has its own table: panchromatic gain 0.942, offset -2.704, ESUN 1571.36.
  const ImdMetadata wv2 = parse_imd(
      imd("WV02", "60.0", "BEGIN_GROUP = BAND_P\n\tabsCalFactor = 0.05;\n\teffectiveBandwidth = 0.28;\nEND_GROUP = BAND_P\n"),
      "wv2.IMD");
  const ReflectanceCoefficients p = reflectance_coefficients(wv2).front();
  EXPECT_NEAR(p.scale * 1000 + p.offset, rho(1000, 0.942, -2.704, 0.05, 0.28, 1571.36), 1e-12);
}

TEST(Toa, KernelWritesReflectanceAndFillAsNaN) {
  const ImdMetadata m = parse_imd(imd("WV03", "45.0", kTwoBands), "hand.IMD");
  const std::vector<ReflectanceCoefficients> c = reflectance_coefficients(m);
  testing::TempDir dir("toa-kernel");
  ChipInfo info;
  info.width = 300, info.height = 200, info.bands = 2, info.type = PixelType::U16;
  auto dn = ChipFile::create(dir.path() / "dn.chip", info);
  for (int b = 0; b < 2; ++b) {
    Image<std::uint16_t> pixels(300, 200);
    for (i64 y = 0; y < 200; ++y)
      for (i64 x = 0; x < 300; ++x) pixels(x, y) = static_cast<std::uint16_t>((x * 7 + y * 3 + b * 11) % 2048);
    dn->write<std::uint16_t>(b, pixels.cview());
  }
  dn->commit();
  info.type = PixelType::F32;
  for (const int threads : {1, 2}) {
    auto out = ChipFile::create(dir.path() / ("rho" + std::to_string(threads) + ".chip"), info);
    StreamOptions so;
    so.threads = threads;
    so.tile_width = so.tile_height = threads == 1 ? 64 : 128;
    const ToaResult r = write_toa_reflectance(*dn, *out, c, so);
    ASSERT_EQ(r.summary.bands.size(), 2u);
    for (int b = 0; b < 2; ++b) {
      Image<float> rho(300, 200);
      out->read(b, Rect{0, 0, 300, 200}, AnyView::of(rho.view()));
      i64 fill = 0;
      for (i64 y = 0; y < 200; ++y)
        for (i64 x = 0; x < 300; ++x) {
          const double v = double((x * 7 + y * 3 + b * 11) % 2048);
          if (v == 0) {
            EXPECT_TRUE(std::isnan(rho(x, y)));
            ++fill;
          } else {
            ASSERT_NEAR(rho(x, y), c[std::size_t(b)].scale * v + c[std::size_t(b)].offset, 1e-6) << x << ", " << y;
          }
        }
      EXPECT_EQ(r.summary.bands[std::size_t(b)].fill, fill);
      EXPECT_EQ(r.summary.bands[std::size_t(b)].valid + fill, 300 * 200);
    }
  }
}

TEST(Toa, ErrorsNameTheFileAndWhatIsMissing) {
  using testing::input_error;
  const char* pan = "BEGIN_GROUP = BAND_P\n\tabsCalFactor = 0.05;\n\teffectiveBandwidth = 0.28;\nEND_GROUP = BAND_P\n";
  EXPECT_NE(input_error([&] { reflectance_coefficients(parse_imd(imd("GE01", "40", pan), "ge.IMD")); }).find("GE01"),
            std::string::npos);
  EXPECT_NE(input_error([&] { reflectance_coefficients(parse_imd(imd("WV03", "-5", pan), "night.IMD")); })
                .find("night.IMD': meanSunEl = -5"),
            std::string::npos);
  const std::string odd = "BEGIN_GROUP = BAND_X\n\tabsCalFactor = 0.05;\n\teffectiveBandwidth = 0.28;\nEND_GROUP = BAND_X\n";
  EXPECT_NE(input_error([&] { reflectance_coefficients(parse_imd(imd("WV03", "40", odd), "odd.IMD")); }).find("no band 'X'"),
            std::string::npos);
  EXPECT_NE(input_error([&] { reflectance_coefficients(parse_imd(imd("WV03", "40", ""), "empty.IMD")); }).find("no BAND_"),
            std::string::npos);
  const std::string no_sat = std::string(pan) + "BEGIN_GROUP = IMAGE_1\n\tmeanSunEl = 40;\nEND_GROUP = IMAGE_1\nEND;\n";
  EXPECT_NE(input_error([&] { reflectance_coefficients(parse_imd(no_sat, "nosat.IMD")); }).find("satId"), std::string::npos);
  // A raster whose band count is not the .IMD's.
  testing::TempDir dir("toa-errors");
  ChipInfo info;
  info.width = info.height = 32, info.bands = 1, info.type = PixelType::U16;
  auto dn = ChipFile::create(dir.path() / "dn.chip", info);
  dn->write<std::uint16_t>(0, Image<std::uint16_t>(info.extent(), std::uint16_t{5}).cview());
  dn->commit();
  info.type = PixelType::F32;
  auto out = ChipFile::create(dir.path() / "out.chip", info);
  const auto two = reflectance_coefficients(parse_imd(imd("WV03", "40", kTwoBands), "two.IMD"));
  EXPECT_NE(input_error([&] { write_toa_reflectance(*dn, *out, two, {}); }).find("calibrates 2"), std::string::npos);
}

}  // namespace
}  // namespace tessera::stereo
