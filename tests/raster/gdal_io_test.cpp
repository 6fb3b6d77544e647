// Round trips through GDAL: types, bands, nodata, georeferencing, RPC
// metadata (real Pleiades data), COG, and clear errors.
#include "tessera/raster/gdal_io.hpp"

#include <gdal.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <atomic>
#include <fstream>
#include <limits>
#include <random>
#include <string>
#include <thread>

#include "tessera/core/chip_file.hpp"
#include "tessera/core/error.hpp"
#include "test_data.hpp"

namespace fs = std::filesystem;
using namespace tessera;
using namespace tessera::raster;

namespace {

fs::path scratch_dir() {
  const fs::path dir = fs::path(TESSERA_BINARY_DIR) / "test-scratch" / ("raster-gdal-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  return dir;
}

template <class T>
Image<T> random_image(i64 w, i64 h, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> dist(0, 30000);
  Image<T> img(w, h);
  for (i64 y = 0; y < h; ++y)
    for (i64 x = 0; x < w; ++x) img(x, y) = static_cast<T>(dist(rng) % 200) + static_cast<T>(std::is_floating_point_v<T> ? 0.25 : 0);
  return img;
}

template <class T>
void expect_equal(const Image<T>& a, const Image<T>& b) {
  ASSERT_EQ(a.width(), b.width());
  ASSERT_EQ(a.height(), b.height());
  i64 diffs = 0;
  for (i64 y = 0; y < a.height(); ++y)
    for (i64 x = 0; x < a.width(); ++x) diffs += !(a(x, y) == b(x, y) || (std::isnan(double(a(x, y))) && std::isnan(double(b(x, y)))));
  EXPECT_EQ(diffs, 0);
}

}  // namespace

template <class T>
class GdalTypedRoundTrip : public ::testing::Test {};
using AllTypes = ::testing::Types<std::uint8_t, std::uint16_t, std::int16_t, std::uint32_t, std::int32_t, float, double>;
TYPED_TEST_SUITE(GdalTypedRoundTrip, AllTypes);

TYPED_TEST(GdalTypedRoundTrip, GeoTiffToChipToGeoTiffKeepsPixelsTypeAndBands) {
  using T = TypeParam;
  const fs::path dir = scratch_dir();
  const Image<T> b0 = random_image<T>(300, 170, 1), b1 = random_image<T>(300, 170, 2);
  GeoTiffOptions gopt;
  gopt.block_size = 64;
  gopt.compression = Compression::Deflate;
  gopt.predictor = true;
  if constexpr (!std::is_floating_point_v<T>) gopt.nodata = 7;
  gopt.metadata = {{kGeoTransformKey, format_geotransform({500000.0, 0.5, 0.0, 4000000.0, 0.0, -0.5})}};
  const fs::path tif = dir / (std::string("in_") + std::string(pixel_type_name(pixel_type_of<T>)) + ".tif");
  export_geotiff(std::vector<AnyView>{AnyView::of(b0.view()), AnyView::of(b1.view())}, tif, gopt);

  const auto src = GdalSource::open(tif);
  EXPECT_EQ(src->info().type, pixel_type_of<T>);
  EXPECT_EQ(src->info().bands, 2);
  EXPECT_EQ(src->info().width, 300);
  EXPECT_EQ(src->info().height, 170);
  if constexpr (!std::is_floating_point_v<T>) {
    ASSERT_TRUE(src->info().nodata.has_value());
    EXPECT_EQ(*src->info().nodata, 7.0);
  } else {
    EXPECT_FALSE(src->info().nodata.has_value());
    ASSERT_TRUE(src->nodata().has_value());
    EXPECT_TRUE(std::isnan(*src->nodata()));
  }
  ASSERT_TRUE(src->geotransform().has_value());
  EXPECT_DOUBLE_EQ((*src->geotransform())[0], 500000.0);
  EXPECT_DOUBLE_EQ((*src->geotransform())[5], -0.5);

  const fs::path chip_path = dir / (std::string("c_") + std::string(pixel_type_name(pixel_type_of<T>)) + ".chip");
  ImportOptions iopt;
  iopt.block_width = 64;
  iopt.block_height = 32;
  iopt.buffer_bytes = 64 * 32 * 8 * 2;  // windows of two blocks: exercises the column split
  const ImportSummary is = import_to_chip(tif, chip_path, iopt);
  // Windows of buffer / (32 rows * 64 columns * sizeof(T)) blocks across.
  const i64 window_width = std::min<i64>(300, 64 * std::max<i64>(1, iopt.buffer_bytes / (32 * 64 * sizeof(T))));
  EXPECT_EQ(is.windows_read, ((300 + window_width - 1) / window_width) * 6);  // x ceil(170 / 32)
  if constexpr (sizeof(T) == 8) {
    EXPECT_EQ(is.windows_read, 3 * 6);
  }
  auto chip = ChipFile::open(chip_path);
  EXPECT_EQ(chip->chip_info().type, pixel_type_of<T>);
  EXPECT_EQ(chip->chip_info().bands, 2);
  expect_equal(chip->read_image<T>(0, Rect{0, 0, 300, 170}), b0);
  expect_equal(chip->read_image<T>(1, Rect{0, 0, 300, 170}), b1);
  ASSERT_TRUE(find_metadata(chip->chip_info().metadata, kGeoTransformKey));

  const fs::path back = dir / (std::string("out_") + std::string(pixel_type_name(pixel_type_of<T>)) + ".tif");
  export_geotiff(*chip, back, GeoTiffOptions{});
  expect_equal(read_image<T>(back, 0), b0);
  expect_equal(read_image<T>(back, 1), b1);
  const auto again = GdalSource::open(back);
  EXPECT_EQ(again->geotransform(), src->geotransform());
  EXPECT_EQ(again->info().nodata, src->info().nodata);
  fs::remove_all(dir);
}

TEST(GdalIo, FloatNodataBecomesNanOnRead) {
  const fs::path dir = scratch_dir();
  Image<float> img(40, 30, 1.5f);
  img(3, 4) = -9999.0f;
  GeoTiffOptions opt;
  opt.nodata = -9999.0;
  export_geotiff(img, dir / "nd.tif", opt);
  const Image<float> back = read_image<float>(dir / "nd.tif");
  EXPECT_TRUE(std::isnan(back(3, 4)));
  EXPECT_EQ(back(5, 5), 1.5f);
  fs::remove_all(dir);
}

TEST(GdalIo, PleiadesRpcSurvivesImportAndExport) {
  const fs::path in = tessera::testing::pleiades(1);
  const auto src = GdalSource::open(in);
  EXPECT_EQ(src->info().width, 1024);
  EXPECT_EQ(src->info().height, 1024);
  EXPECT_EQ(src->info().type, PixelType::U16);
  ASSERT_FALSE(src->rpc().empty());
  const auto line_off = find_metadata(src->rpc(), "LINE_OFF");
  ASSERT_TRUE(line_off);

  const fs::path dir = scratch_dir();
  import_to_chip(in, dir / "p.chip");
  auto chip = ChipFile::open(dir / "p.chip");
  const Metadata rpc = rpc_metadata(chip->chip_info().metadata);
  EXPECT_EQ(rpc.size(), src->rpc().size());
  EXPECT_EQ(find_metadata(rpc, "LINE_OFF"), line_off);
  EXPECT_EQ(find_metadata(rpc, "SAMP_NUM_COEFF"), find_metadata(src->rpc(), "SAMP_NUM_COEFF"));

  // Pixels are identical to GDAL's own read.
  const Image<std::uint16_t> direct = read_image<std::uint16_t>(in);
  expect_equal(chip->read_image<std::uint16_t>(0, Rect{0, 0, 1024, 1024}), direct);

  // COG export keeps the RPC tags.
  GeoTiffOptions opt;
  opt.cog = true;
  export_geotiff(*chip, dir / "p_cog.tif", opt);
  const auto cog = GdalSource::open(dir / "p_cog.tif");
  EXPECT_EQ(find_metadata(cog->rpc(), "LINE_OFF"), line_off);
  EXPECT_EQ(find_metadata(cog->rpc(), "LINE_DEN_COEFF"), find_metadata(src->rpc(), "LINE_DEN_COEFF"));
  GDALDatasetH ds = GDALOpen((dir / "p_cog.tif").c_str(), GA_ReadOnly);
  ASSERT_NE(ds, nullptr);
  const char* layout = GDALGetMetadataItem(ds, "LAYOUT", "IMAGE_STRUCTURE");
  ASSERT_NE(layout, nullptr);
  EXPECT_STREQ(layout, "COG");
  GDALClose(ds);
  expect_equal(read_image<std::uint16_t>(dir / "p_cog.tif"), direct);
  // No temporary file is left behind.
  for (const auto& e : fs::directory_iterator(dir))
    EXPECT_EQ(e.path().string().find(".partial-"), std::string::npos) << e.path();
  fs::remove_all(dir);
}

TEST(GdalIo, WindowedReadsFromSeveralThreadsMatchWholeRead) {
  const fs::path in = tessera::testing::pleiades(2);
  const auto src = GdalSource::open(in);
  const Image<std::uint16_t> whole = read_image<std::uint16_t>(in);
  std::vector<std::thread> threads;
  std::atomic<i64> mismatches{0};
  for (int t = 0; t < 4; ++t)
    threads.emplace_back([&, t] {
      for (i64 y = t * 50; y + 64 <= src->info().height; y += 200) {
        Image<std::uint16_t> tile(Rect{100, y, 300, 64});
        src->read(0, tile.rect(), AnyView::of(tile.view()));
        for (i64 yy = y; yy < y + 64; ++yy)
          for (i64 x = 100; x < 400; ++x) mismatches += tile(x, yy) != whole(x, yy);
      }
    });
  for (auto& th : threads) th.join();
  EXPECT_EQ(mismatches.load(), 0);
}

TEST(GdalIo, ClearErrors) {
  const fs::path dir = scratch_dir();
  try {
    GdalSource::open(dir / "missing.tif");
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("missing.tif"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("does not exist"), std::string::npos);
  }
  { std::ofstream(dir / "junk.tif") << "not a raster"; }
  EXPECT_THROW(GdalSource::open(dir / "junk.tif"), InputError);
  // An unsupported pixel type (complex).
  GDALDatasetH ds = GDALCreate(GDALGetDriverByName("GTiff"), (dir / "cplx.tif").c_str(), 8, 8, 1, GDT_CFloat32, nullptr);
  ASSERT_NE(ds, nullptr);
  GDALClose(ds);
  try {
    GdalSource::open(dir / "cplx.tif");
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("CFloat32"), std::string::npos) << e.what();
  }
  const auto src = GdalSource::open(tessera::testing::pleiades(1));
  Image<std::uint16_t> buf(Rect{1000, 1000, 50, 50});
  EXPECT_THROW(src->read(0, buf.rect(), AnyView::of(buf.view())), InputError);  // window off the raster
  EXPECT_THROW(src->read(1, Rect{0, 0, 50, 50}, AnyView::of(buf.view())), InputError);  // no band 1
  GeoTiffOptions bad;
  bad.block_size = 100;
  EXPECT_THROW(export_geotiff(Image<float>(4, 4, 0.f), dir / "x.tif", bad), InputError);
  EXPECT_FALSE(fs::exists(dir / "x.tif"));
  // Bad options: the message names the option, its value and what is allowed.
  auto message = [](const auto& options) -> std::string {
    try {
      options.validate();
    } catch (const InputError& e) {
      return e.what();
    }
    return "no error";
  };
  EXPECT_EQ(message(bad), "geotiff option block_size = 100: must be a multiple of 16 in 16 .. 4096");
  EXPECT_EQ(message(GeoTiffOptions{.compression = Compression::Deflate, .compression_level = 10}),
            "geotiff option compression_level = 10: allowed are 0 (GDAL's default) to 9 for deflate");
  EXPECT_EQ(message(GeoTiffOptions{.compression = Compression::Zstd, .compression_level = 23}),
            "geotiff option compression_level = 23: allowed are 0 (GDAL's default) to 22 for zstd");
  EXPECT_EQ(message(GeoTiffOptions{.compression = Compression::None, .compression_level = 5}), "no error");
  EXPECT_EQ(message(GeoTiffOptions{.rows_per_write = -1}), "geotiff option rows_per_write = -1: must be >= 0");
  EXPECT_EQ(message(GeoTiffOptions{.threads = 0}), "geotiff option threads = 0: must be >= 1");
  EXPECT_EQ(message(GeoTiffOptions{}), "no error");
  EXPECT_EQ(message(ImportOptions{.block_width = 8}), "import option block_width = 8: must be in 16 .. 8192");
  EXPECT_EQ(message(ImportOptions{.block_height = 9000}), "import option block_height = 9000: must be in 16 .. 8192");
  EXPECT_EQ(message(ImportOptions{.block_width = 16, .block_height = 16, .buffer_bytes = 100}),
            "import option buffer_bytes = 100: must hold at least one block of 16 x 16 8-byte pixels (2048 bytes)");
  EXPECT_EQ(message(ImportOptions{}), "no error");
  EXPECT_THROW(import_to_chip(tessera::testing::pleiades(1), dir / "x.chip", ImportOptions{.block_width = 8}),
               InputError);
  EXPECT_FALSE(fs::exists(dir / "x.chip"));
  EXPECT_THROW(parse_geotransform("1 2 3"), InputError);
  fs::remove_all(dir);
}

TEST(GdalIo, ExportIsTiledAndCompressedAsAskedAndKeepsNan) {
  // Every compression, plain tiled and COG, on a float32 chip with NaN: the
  // file is tiled with the requested block (COG: GDAL's COG layout with
  // overviews), declares the compression GDAL reports back, and the pixels
  // (NaN included) come back unchanged.
  const fs::path dir = scratch_dir();
  Image<float> img = random_image<float>(333, 210, 5);
  for (i64 x = 0; x < 333; ++x) img(x, 100) = std::numeric_limits<float>::quiet_NaN();
  ChipInfo ci;
  ci.width = 333;
  ci.height = 210;
  ci.type = PixelType::F32;
  auto chip = ChipFile::create(dir / "nan.chip", ci);
  chip->write<float>(0, img.cview());
  chip->commit();
  const auto src = ChipFile::open(dir / "nan.chip");
  const std::pair<Compression, const char*> kinds[] = {
      {Compression::None, nullptr}, {Compression::Deflate, "DEFLATE"}, {Compression::Zstd, "ZSTD"}, {Compression::Lzw, "LZW"}};
  for (const auto& [compression, name] : kinds)
    for (const bool cog : {false, true}) {
      GeoTiffOptions o;
      o.compression = compression;
      o.cog = cog;
      o.block_size = 128;
      const fs::path out = dir / ((name ? std::string(name) : std::string("NONE")) + (cog ? "_cog" : "") + ".tif");
      export_geotiff(*src, out, o);
      GDALDatasetH ds = GDALOpen(out.c_str(), GA_ReadOnly);
      ASSERT_NE(ds, nullptr) << out;
      int bw = 0, bh = 0;
      GDALGetBlockSize(GDALGetRasterBand(ds, 1), &bw, &bh);
      EXPECT_EQ(bw, 128) << out;
      EXPECT_EQ(bh, 128) << out;
      const char* c = GDALGetMetadataItem(ds, "COMPRESSION", "IMAGE_STRUCTURE");
      if (name) {
        ASSERT_NE(c, nullptr) << out;
        EXPECT_STREQ(c, name) << out;
      } else {
        EXPECT_EQ(c, nullptr) << out;
      }
      if (cog) {
        const char* layout = GDALGetMetadataItem(ds, "LAYOUT", "IMAGE_STRUCTURE");
        ASSERT_NE(layout, nullptr) << out;
        EXPECT_STREQ(layout, "COG") << out;
      }
      GDALClose(ds);
      expect_equal(read_image<float>(out), img);
    }
  fs::remove_all(dir);
}
