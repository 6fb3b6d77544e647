// AOI chips (chips.hpp) against GDAL's own RPC transformer: a world point
// projects to the same pixel in the scene and in the chip minus the window's
// origin, to 1e-6 px; the chip's pixels are the scene's; its _RPC.TXT is the
// RPC GDAL reads; images that miss the AOI are skipped, partial cover is
// clipped or skipped; a 40000 x 40000 scene is cut under a 32 MiB budget;
// the AOI polygon comes from KML and GeoJSON; bad AOI files are refused.
#include <gtest/gtest.h>

#include <cpl_string.h>
#include <gdal.h>

#include <filesystem>
#include <fstream>
#include <iomanip>

#include <nlohmann/json.hpp>

#include "cached_dir.hpp"
#include "gdal_rpc_transformer.hpp"
#include "input_error.hpp"
#include "temp_dir.hpp"
#include "tessera/core/image.hpp"
#include "tessera/raster/aoi_polygon.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "tessera/stereo/chips.hpp"
#include "tessera/stereo/synthetic_aoi.hpp"

namespace tessera::stereo {
namespace {

namespace fs = std::filesystem;
using Polygon = std::vector<std::array<double, 2>>;

struct SceneAoi {
  fs::path dir;
  nlohmann::json config;
  Polygon aoi;
};

const SceneAoi& scene_aoi() {
  static const SceneAoi* made = [] {
    auto* a = new SceneAoi;
    a->dir = fs::path(TESSERA_BINARY_DIR) / "test_output" / "chips_aoi";
    testing::cached_dir(a->dir, [a] {
      SyntheticAoiOptions so;
      so.out_dir = a->dir;
      so.size = 600;
      so.images = 2;
      so.seed = 9;
      so.write_points = false;
      so.stream.threads = 2;
      write_synthetic_aoi(so);
    });
    a->config = nlohmann::json::parse(std::ifstream(a->dir / "aoi.json"));
    for (const auto& c : a->config["aoi_lonlat"]) a->aoi.push_back({c[0].get<double>(), c[1].get<double>()});
    return a;
  }();
  return *made;
}

// The polygon moved by (dlon, dlat) and shrunk by `scale` about its centre.
Polygon moved(const Polygon& p, double scale, double dlon, double dlat) {
  double clon = 0, clat = 0;
  for (const auto& v : p) clon += v[0] / double(p.size()), clat += v[1] / double(p.size());
  Polygon out;
  for (const auto& v : p) out.push_back({clon + scale * (v[0] - clon) + dlon, clat + scale * (v[1] - clat) + dlat});
  return out;
}

void write_geojson(const fs::path& path, const Polygon& p) {
  std::ofstream out(path);
  out << std::setprecision(15) << R"({"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {},)"
      << R"( "geometry": {"type": "Polygon", "coordinates": [[)";
  for (std::size_t k = 0; k <= p.size(); ++k)
    out << (k ? ", " : "") << "[" << p[k % p.size()][0] << ", " << p[k % p.size()][1] << "]";
  out << "]]}}]}\n";
}

ChipOptions options_for(const nlohmann::json& config) {
  ChipOptions o;
  o.height_min = config["height_range_m"][0];
  o.height_max = config["height_range_m"][1];
  o.margin_px = 10;
  o.stream.threads = 2;
  return o;
}

std::vector<AoiImage> images_of(const SceneAoi& a) {
  return {{"synth_01", a.dir / "images" / "synth_01.tif", {}}, {"synth_02", a.dir / "images" / "synth_02.tif", {}}};
}

TEST(Chips, AWorldPointLandsOnTheSamePixelInSceneAndChipByGdal) {
  const SceneAoi& a = scene_aoi();
  testing::TempDir dir("chips-gdal");
  const Polygon aoi = moved(a.aoi, 0.5, 0, 0);
  const auto results = cut_chips(images_of(a), aoi, dir.path(), options_for(a.config));
  ASSERT_EQ(results.size(), 2u);
  const double h0 = a.config["height_range_m"][0], h1 = a.config["height_range_m"][1];
  for (const ChipResult& r : results) {
    ASSERT_TRUE(r.skipped.empty()) << r.skipped;
    EXPECT_FALSE(r.clipped);
    EXPECT_LT(r.window.width, 600);
    EXPECT_GT(r.window.width, 150);
    const testing::GdalRpcTransformer scene(r.image), chip(r.chip);
    double worst = 0;
    for (int i = 0; i <= 4; ++i)
      for (int j = 0; j <= 4; ++j)
        for (const double h : {h0, 0.5 * (h0 + h1), h1}) {
          const double lon = aoi[0][0] + 0.25 * i * (aoi[1][0] - aoi[0][0]) + 0.25 * j * (aoi[3][0] - aoi[0][0]);
          const double lat = aoi[0][1] + 0.25 * i * (aoi[1][1] - aoi[0][1]) + 0.25 * j * (aoi[3][1] - aoi[0][1]);
          double ps = 0, ls = 0, pc = 0, lc = 0;
          ASSERT_TRUE(scene.project(lon, lat, h, ps, ls));
          ASSERT_TRUE(chip.project(lon, lat, h, pc, lc));
          worst = std::max({worst, std::abs(ps - double(r.window.x) - pc), std::abs(ls - double(r.window.y) - lc)});
          // Inside the chip, away from its margin's edge.
          EXPECT_GT(pc, 0.0);
          EXPECT_LT(pc, double(r.window.width));
        }
    EXPECT_LT(worst, 1e-6) << r.id;
    // The pixels are the scene's window.
    const auto s = raster::GdalSource::open(r.image);
    const auto c = raster::GdalSource::open(r.chip);
    ASSERT_EQ(c->info().type, s->info().type);
    Image<std::uint16_t> want(r.window), got(c->info().extent());
    s->read(0, r.window, AnyView::of(want.view()));
    c->read(0, c->info().extent(), AnyView::of(got.view()));
    for (i64 y = 0; y < r.window.height; ++y)
      for (i64 x = 0; x < r.window.width; ++x) ASSERT_EQ(got(x, y), want(x + r.window.x, y + r.window.y));
    EXPECT_TRUE(fs::exists(dir.path() / (r.id + ".IMD")));
    // The _RPC.TXT alone gives GDAL the same camera: a copy of the pixels
    // without RPC tags, with the sidecar beside it.
    const fs::path bare = dir.path() / ("bare_" + r.id + ".tif");
    raster::export_geotiff(*c, bare);
    fs::copy_file(dir.path() / (r.id + "_RPC.TXT"), dir.path() / ("bare_" + r.id + "_RPC.TXT"));
    const testing::GdalRpcTransformer sidecar(bare);
    double p1 = 0, l1 = 0, p2 = 0, l2 = 0;
    ASSERT_TRUE(sidecar.project(aoi[0][0], aoi[0][1], h0, p1, l1));
    ASSERT_TRUE(chip.project(aoi[0][0], aoi[0][1], h0, p2, l2));
    EXPECT_NEAR(p1, p2, 1e-9);
    EXPECT_NEAR(l1, l2, 1e-9);
  }
  const auto listing = nlohmann::json::parse(std::ifstream(dir.path() / "chips.json"));
  EXPECT_EQ(listing["chips"].size(), 2u);
}

TEST(Chips, ImagesOffTheAoiAreSkippedAndPartialCoverClippedOrSkipped) {
  const SceneAoi& a = scene_aoi();
  testing::TempDir dir("chips-cover");
  ChipOptions o = options_for(a.config);
  const auto away = cut_chips(images_of(a), moved(a.aoi, 0.5, 1.0, 0), dir.path() / "away", o);
  for (const auto& r : away) EXPECT_EQ(r.skipped, "does not cover the AOI");
  // Half the AOI's width east: the east edge of the polygon leaves the images.
  const double width = a.aoi[1][0] - a.aoi[0][0];
  const Polygon half_out = moved(a.aoi, 0.5, 0.5 * width, 0);
  const auto clipped = cut_chips(images_of(a), half_out, dir.path() / "clip", o);
  for (const auto& r : clipped) {
    EXPECT_TRUE(r.skipped.empty());
    EXPECT_TRUE(r.clipped);
    EXPECT_EQ(r.window.right(), 600);
  }
  o.partial = PartialCover::Skip;
  const auto skipped = cut_chips(images_of(a), half_out, dir.path() / "skip", o);
  for (const auto& r : skipped) EXPECT_NE(r.skipped.find("in part"), std::string::npos);
}

TEST(Chips, AHugeSceneIsCutUnderASmallBudget) {
  const SceneAoi& a = scene_aoi();
  testing::TempDir dir("chips-huge");
  // A sparse 40000 x 40000 UInt16 GeoTIFF (no tile written: a few KB) with
  // the synthetic image's RPC: the AOI lands near the scene's top-left.
  const fs::path huge = dir.path() / "huge.tif";
  {
    GDALAllRegister();
    char** co = nullptr;
    co = CSLSetNameValue(co, "TILED", "YES");
    co = CSLSetNameValue(co, "SPARSE_OK", "TRUE");
    co = CSLSetNameValue(co, "BIGTIFF", "YES");
    GDALDatasetH ds = GDALCreate(GDALGetDriverByName("GTiff"), huge.c_str(), 40000, 40000, 1, GDT_UInt16, co);
    CSLDestroy(co);
    ASSERT_NE(ds, nullptr);
    GDALDatasetH src = GDALOpen((a.dir / "images" / "synth_01.tif").c_str(), GA_ReadOnly);
    GDALSetMetadata(ds, GDALGetMetadata(src, "RPC"), "RPC");
    GDALClose(src);
    GDALClose(ds);
  }
  ChipOptions o = options_for(a.config);
  o.stream.memory_budget = 32LL << 20;
  const auto r = cut_chips({{"huge", huge, {}}}, moved(a.aoi, 0.5, 0, 0), dir.path() / "out", o);
  ASSERT_EQ(r.size(), 1u);
  ASSERT_TRUE(r[0].skipped.empty()) << r[0].skipped;
  EXPECT_LT(r[0].window.width, 600);
  EXPECT_EQ(raster::GdalSource::open(r[0].chip)->info().width, r[0].window.width);
}

TEST(Chips, ThePolygonFromKmlAndGeoJson) {
  const SceneAoi& a = scene_aoi();
  const Polygon kml = raster::read_aoi_polygon(a.dir / "aoi.kml");
  ASSERT_EQ(kml.size(), a.aoi.size());
  for (std::size_t k = 0; k < kml.size(); ++k) {
    EXPECT_NEAR(kml[k][0], a.aoi[k][0], 1e-7);
    EXPECT_NEAR(kml[k][1], a.aoi[k][1], 1e-7);
  }
  testing::TempDir dir("chips-polygon");
  write_geojson(dir.path() / "aoi.geojson", a.aoi);
  const Polygon geojson = raster::read_aoi_polygon(dir.path() / "aoi.geojson");
  ASSERT_EQ(geojson.size(), a.aoi.size());
  EXPECT_NEAR(geojson[2][0], a.aoi[2][0], 1e-12);
  EXPECT_NEAR(geojson[2][1], a.aoi[2][1], 1e-12);
  // Files that hold no AOI polygon.
  std::ofstream(dir.path() / "point.geojson")
      << R"({"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {}, "geometry": {"type": "Point", "coordinates": [1, 2]}}]})";
  EXPECT_NE(testing::input_error([&] { raster::read_aoi_polygon(dir.path() / "point.geojson"); }).find("no polygon"),
            std::string::npos);
  std::ofstream(dir.path() / "junk.kml") << "not a vector file";
  EXPECT_NE(testing::input_error([&] { raster::read_aoi_polygon(dir.path() / "junk.kml"); }).find("junk.kml"),
            std::string::npos);
  EXPECT_NE(testing::input_error([&] { raster::read_aoi_polygon(dir.path() / "missing.kml"); }).find("no such AOI file"),
            std::string::npos);
}

}  // namespace
}  // namespace tessera::stereo
