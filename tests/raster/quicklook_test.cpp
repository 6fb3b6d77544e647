// Quicklooks: grey percentile stretch, colour maps with NaN in a distinct
// colour, the legend sidecar, streamed downsampling, nodata, errors.
#include "tessera/raster/quicklook.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>
#include <limits>
#include <nlohmann/json.hpp>

#include "tessera/core/error.hpp"
#include "tessera/core/raster_source.hpp"
#include "tessera/raster/gdal_io.hpp"

namespace fs = std::filesystem;
using namespace tessera;
using namespace tessera::raster;

namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

fs::path scratch_dir() {
  const fs::path dir = fs::path(TESSERA_BINARY_DIR) / "test-scratch" / ("raster-ql-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  return dir;
}

// value = x (0 .. w-1), NaN in the block x < 20, y < 10.
ImageRaster<float> ramp(i64 w, i64 h) {
  std::vector<Image<float>> b;
  b.emplace_back(w, h);
  for (i64 y = 0; y < h; ++y)
    for (i64 x = 0; x < w; ++x) b[0](x, y) = (x < 20 && y < 10) ? kNaN : static_cast<float>(x);
  return ImageRaster<float>(std::move(b));
}

nlohmann::json read_json(const fs::path& p) {
  std::ifstream in(p);
  return nlohmann::json::parse(in);
}

}  // namespace

TEST(Quicklook, GrayPercentileStretchAndLegend) {
  const fs::path dir = scratch_dir();
  const auto src = ramp(300, 200);
  const QuicklookSummary s = write_quicklook(src, dir / "q.png");
  EXPECT_EQ(s.factor, 1);
  EXPECT_EQ(s.invalid_pixels, 200);
  // The 2nd and 98th percentiles of x = 0..299 (minus the NaN block).
  EXPECT_NEAR(s.low, 6.0, 1.0);
  EXPECT_NEAR(s.high, 293.0, 1.0);
  const Image<std::uint8_t> png = read_image<std::uint8_t>(dir / "q.png");
  ASSERT_EQ(png.width(), 300);
  ASSERT_EQ(png.height(), 200);
  EXPECT_EQ(png(5, 5), 0);      // NaN
  EXPECT_EQ(png(0, 100), 1);    // below low: clamped to the lowest valid level
  EXPECT_EQ(png(299, 100), 255);
  for (i64 x = 1; x < 300; ++x) EXPECT_GE(png(x, 100), png(x - 1, 100));
  const auto legend = read_json(dir / "q.png.json");
  EXPECT_EQ(legend["colormap"], "gray");
  EXPECT_DOUBLE_EQ(legend["low"].get<double>(), s.low);
  EXPECT_DOUBLE_EQ(legend["high"].get<double>(), s.high);
  fs::remove_all(dir);
}

TEST(Quicklook, ColourMapShowsNanDistinctly) {
  const fs::path dir = scratch_dir();
  const auto src = ramp(256, 64);
  QuicklookOptions opt;
  opt.colormap = parse_colormap("turbo");
  opt.low_value = 0.0;
  opt.high_value = 255.0;
  write_quicklook(src, dir / "c.png", opt);
  const auto info = GdalSource::open(dir / "c.png")->info();
  ASSERT_EQ(info.bands, 3);
  const Image<std::uint8_t> r = read_image<std::uint8_t>(dir / "c.png", 0), g = read_image<std::uint8_t>(dir / "c.png", 1),
                            b = read_image<std::uint8_t>(dir / "c.png", 2);
  i64 magenta_valid = 0, magenta_nan = 0;
  for (i64 y = 0; y < 64; ++y)
    for (i64 x = 0; x < 256; ++x) {
      const bool magenta = r(x, y) == 255 && g(x, y) == 0 && b(x, y) == 255;
      if (x < 20 && y < 10) magenta_nan += magenta;
      else magenta_valid += magenta;
    }
  EXPECT_EQ(magenta_nan, 200);
  EXPECT_EQ(magenta_valid, 0);
  // Turbo runs from dark blue (low) to dark red (high).
  EXPECT_GT(b(21, 40), r(21, 40));
  EXPECT_GT(r(250, 40), b(250, 40));
  const auto legend = read_json(dir / "c.png.json");
  EXPECT_EQ(legend["nan_color"], nlohmann::json({255, 0, 255}));
  EXPECT_EQ(legend["stretch"], "fixed range");
  fs::remove_all(dir);
}

TEST(Quicklook, LargeRasterIsDownsampledByBoxMeans) {
  // 3000 x 1000 u16 with nodata 0 in a stripe; max_size 500 -> factor 6.
  std::vector<Image<std::uint16_t>> b;
  b.emplace_back(3000, 1000);
  for (i64 y = 0; y < 1000; ++y)
    for (i64 x = 0; x < 3000; ++x) b[0](x, y) = (y >= 300 && y < 306) ? 0 : static_cast<std::uint16_t>(x + y);
  const ImageRaster<std::uint16_t> src(std::move(b), 0.0);
  i64 factor = 0;
  const Image<float> ov = overview(src, 0, 500, &factor);
  EXPECT_EQ(factor, 6);
  EXPECT_EQ(ov.width(), 500);
  EXPECT_EQ(ov.height(), 167);
  // Box (i, j) averages x + y over 6 x 6 pixels: 6i + 2.5 + 6j + 2.5.
  EXPECT_FLOAT_EQ(ov(10, 20), 6 * 10 + 6 * 20 + 5.0f);
  EXPECT_TRUE(std::isnan(ov(7, 50)));           // rows 300..305: all nodata
  EXPECT_FLOAT_EQ(ov(0, 166), 6 * 166 + 1.5f + 2.5f);  // last row holds rows 996..999 only
}

TEST(Quicklook, ClearErrors) {
  const auto src = ramp(40, 30);
  const fs::path dir = scratch_dir();
  EXPECT_THROW(parse_colormap("rainbowz"), InputError);
  QuicklookOptions bad_band;
  bad_band.band = 1;
  EXPECT_THROW(write_quicklook(src, dir / "x.png", bad_band), InputError);
  QuicklookOptions bad_pct;
  bad_pct.low_percentile = 60;
  bad_pct.high_percentile = 40;
  EXPECT_THROW(write_quicklook(src, dir / "x.png", bad_pct), InputError);
  EXPECT_FALSE(fs::exists(dir / "x.png"));
  // Bad options: the message names the option, its value and what is allowed.
  auto message = [](const QuicklookOptions& options) -> std::string {
    try {
      options.validate();
    } catch (const InputError& e) {
      return e.what();
    }
    return "no error";
  };
  EXPECT_EQ(message(QuicklookOptions{}), "no error");
  EXPECT_EQ(message(QuicklookOptions{.band = -1}), "quicklook option band = -1: must be >= 0");
  EXPECT_EQ(message(bad_pct),
            "quicklook options low_percentile, high_percentile = 60, 40: need 0 <= low < high <= 100");
  EXPECT_EQ(message(QuicklookOptions{.low_value = 3}),
            "quicklook options low_value, high_value: a fixed range needs both (low_value alone is set)");
  EXPECT_EQ(message(QuicklookOptions{.low_value = 3, .high_value = 1}),
            "quicklook options low_value, high_value = 3, 1: need finite low < high");
  EXPECT_EQ(message(QuicklookOptions{.max_size = 8}), "quicklook option max_size = 8: must be in 16 .. 65536");
  fs::remove_all(dir);
}
