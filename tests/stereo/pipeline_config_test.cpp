// parse_pipeline_config(): defaults from the stages' own options, paths
// resolved against the configuration's folder, the resolved configuration
// parsing back to itself, images from a folder, full scenes with the AOI
// polygon (the chips and toa stages), and the errors (unknown
// keys with their path, wrong types, bad values, exclusive and missing
// keys) naming the file and the key.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <fstream>

#include "input_error.hpp"
#include "temp_dir.hpp"
#include "tessera/stereo/pipeline_config.hpp"

namespace tessera::stereo {
namespace {

using ::testing::HasSubstr;
using nlohmann::json;
using tessera::testing::input_error;

json minimal() {
  return {{"images", {{{"id", "a"}, {"image", "images/a.tif"}}, {{"image", "images/b.tif"}}}},
          {"lidar", "lidar.tif"},
          {"height_range_m", {-10, 40}}};
}

std::string error_of(const json& j) {
  return input_error([&] { parse_pipeline_config(j, "/data/aoi", "run.json"); });
}

TEST(PipelineConfig, DefaultsAreTheStagesOwnAndPathsResolve) {
  const PipelineConfig c = parse_pipeline_config(minimal(), "/data/aoi", "run.json");
  ASSERT_EQ(c.images.size(), 2u);
  EXPECT_EQ(c.images[0].id, "a");
  EXPECT_EQ(c.images[1].id, "b");  // the file's stem
  EXPECT_EQ(c.images[0].image, "/data/aoi/images/a.tif");
  EXPECT_EQ(c.lidar, "/data/aoi/lidar.tif");
  EXPECT_EQ(c.rectify.tile, RectifyOptions{}.tile);
  EXPECT_EQ(c.match.paths, SgmOptions{}.paths);
  EXPECT_EQ(c.align.max_shift_m, AlignOptions{}.max_shift_m);
  EXPECT_EQ(c.ground_truth.max_gap_cells, geometry::GapFillOptions{}.max_gap_cells);
  EXPECT_EQ(c.pairs.selection.intersection_max_deg, PairSelectionOptions{}.intersection_max_deg);
  EXPECT_EQ(c.eval.matchers, std::vector<std::string>{"sgm"});
}

TEST(PipelineConfig, TheResolvedConfigurationParsesBackToItself) {
  json j = minimal();
  j["match"] = {{"paths", 4}, {"lr_check", 2.5}};
  j["pairs"] = {{"max_time_difference_days", 30}, {"max_pairs", 3}};
  j["export"] = {{"kitti", true}};
  j["aoi_lonlat"] = {{-81.1, 30.1}, {-81.0, 30.1}, {-81.0, 30.2}};
  const PipelineConfig c = parse_pipeline_config(j, "/data/aoi", "run.json");
  const json resolved = c.to_json();
  const PipelineConfig again = parse_pipeline_config(resolved, "/elsewhere", "resolved.json");
  EXPECT_EQ(again.to_json(), resolved);  // absolute paths: the folder no longer matters
  EXPECT_EQ(again.match.paths, 4);
  EXPECT_EQ(again.pairs.max_pairs, 3);
  EXPECT_TRUE(again.export_.kitti);
  EXPECT_EQ(c.stage_options("match")["lr_check"], 2.5);
}

TEST(PipelineConfig, ImagesFromAFolder) {
  testing::TempDir dir("pipeline-config");
  std::filesystem::create_directories(dir / "scenes");
  for (const char* f : {"z.tif", "a.NTF", "notes.txt", "m.tiff"}) std::ofstream(dir.path() / "scenes" / f) << "x";
  json j = minimal();
  j.erase("images");
  j["images_dir"] = "scenes";
  const PipelineConfig c = parse_pipeline_config(j, dir.path(), "run.json");
  ASSERT_EQ(c.images.size(), 3u);
  EXPECT_EQ(c.images[0].id, "a");
  EXPECT_EQ(c.images[1].id, "m");
  EXPECT_EQ(c.images[2].id, "z");
}

TEST(PipelineConfig, FullScenesWithTheAoiPolygon) {
  json j = minimal();
  j["scenes"] = j["images"];
  j.erase("images");
  j["aoi_kml"] = "aoi.kml";
  j["chips"] = {{"margin_px", 8}, {"partial", "skip"}};
  j["toa"] = {{"enabled", true}};
  const PipelineConfig c = parse_pipeline_config(j, "/data/aoi", "run.json");
  EXPECT_TRUE(c.images.empty());
  ASSERT_EQ(c.scenes.size(), 2u);
  EXPECT_EQ(c.scenes[1].id, "b");
  EXPECT_EQ(c.aoi_kml, "/data/aoi/aoi.kml");
  EXPECT_EQ(c.chips.margin_px, 8);
  EXPECT_TRUE(c.toa.enabled);
  const PipelineConfig again = parse_pipeline_config(c.to_json(), "/elsewhere", "resolved.json");
  EXPECT_EQ(again.to_json(), c.to_json());
  EXPECT_EQ(again.scenes.size(), 2u);
  EXPECT_EQ(again.chips.partial, "skip");

  json both = j;
  both["images"] = j["scenes"];
  EXPECT_THAT(error_of(both), HasSubstr("scenes and images exclude each other"));
  json no_polygon = j;
  no_polygon.erase("aoi_kml");
  EXPECT_THAT(error_of(no_polygon), HasSubstr("scenes need the AOI polygon the chips are cut to: aoi_lonlat or aoi_kml"));
  json bad_partial = j;
  bad_partial["chips"] = {{"partial", "crop"}};
  EXPECT_THAT(error_of(bad_partial), HasSubstr("chips.partial = \"crop\""));
  json one = j;
  one["scenes"] = {{{"image", "a.tif"}}};
  EXPECT_THAT(error_of(one), HasSubstr("run.json: scenes must name at least two images"));
}

TEST(PipelineConfig, ErrorsNameTheFileAndTheKey) {
  json j = minimal();
  j["rectify"] = {{"tiel", 300}};
  EXPECT_THAT(error_of(j), HasSubstr("run.json: unknown key 'rectify.tiel' (known: dem_margin_m, interpolation"));
  j = minimal();
  j["colour"] = 1;
  EXPECT_THAT(error_of(j), HasSubstr("unknown key 'colour'"));
  j = minimal();
  j["match"] = {{"paths", 6}};
  EXPECT_THAT(error_of(j), HasSubstr("run.json: match.paths must be 4 or 8"));
  j = minimal();
  j["match"] = {{"paths", "eight"}};
  EXPECT_THAT(error_of(j), HasSubstr("match.paths must be an integer, got \"eight\""));
  j = minimal();
  j["match"] = {{"algo", "magic"}};
  EXPECT_THAT(error_of(j), HasSubstr("match.algo = \"magic\": "));
  j = minimal();
  j["match"] = {{"algo", "mgm"}, {"paths", 4}};
  EXPECT_THAT(error_of(j), HasSubstr("run.json: match.paths must be 8 with algo = mgm"));
  j = minimal();
  j["images"][1]["imdd"] = "x";
  EXPECT_THAT(error_of(j), HasSubstr("unknown key 'images[1].imdd'"));
  j = minimal();
  j["images"][1]["id"] = "a";
  EXPECT_THAT(error_of(j), HasSubstr("holds the id 'a' twice"));
  j = minimal();
  j["dem"] = "dem.tif";
  EXPECT_THAT(error_of(j), HasSubstr("exclude each other"));
  j = minimal();
  j.erase("height_range_m");
  EXPECT_THAT(error_of(j), HasSubstr("height_range_m is required (or dem)"));
  j = minimal();
  j.erase("lidar");
  EXPECT_THAT(error_of(j), HasSubstr("lidar is required"));
  j = minimal();
  j["height_range_m"] = {40, -10};
  EXPECT_THAT(error_of(j), HasSubstr("MIN < MAX"));
  j = minimal();
  j["pairs"] = {{"intersection_min_deg", 50}};
  EXPECT_THAT(error_of(j), HasSubstr("intersection_min_deg = 50"));
  j = minimal();
  j["images"] = {{{"image", "a.tif"}}};
  EXPECT_THAT(error_of(j), HasSubstr("at least two images"));
}

}  // namespace
}  // namespace tessera::stereo
