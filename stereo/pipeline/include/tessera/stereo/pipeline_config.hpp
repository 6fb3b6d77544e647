// The configuration of `tessera run`: one JSON file naming an AOI's inputs
// and every stage's options. The aoi.json that `tessera synth` writes is one
// and runs as is.
//
//   {
//     "name": "Jacksonville tile 3",             optional, for the report
//     "images": [{"id": "a", "image": "a.tif", "imd": "a.IMD"}, ...],
//         or "images_dir": "chips/"               (every .tif/.ntf, ids = stems)
//         or "scenes" / "scenes_dir": the same for full scenes, which the
//         chips stage cuts to the AOI polygon (aoi_lonlat or aoi_kml)
//     "lidar": "lidar.tif",                      a DSM raster on a UTM grid or a LAS file
//     "height_range_m": [MIN, MAX]  or  "dem": "dem.tif"   the scene's heights
//     "aoi_lonlat": [[lon, lat], ...],           optional: the AOI polygon (its mean is the centre)
//     "aoi_kml":                                 the polygon as a KML/GeoJSON file (the chips
//                                                stage reads it when aoi_lonlat is not given)
//     "gsd_m", "utm_epsg", "truth":              recorded only (what synth writes beside them)
//     "chips":        {"margin_px", "partial"},  (with scenes)
//     "toa":          {"enabled"},               top-of-atmosphere reflectance of every image
//                                                (its .IMD) before the later stages; off by default
//     "keypoints":    {"window", "margin", "max_keypoints"}, every image's SIFT keypoints, detected
//                                                once and used by adjust and rectify
//     "adjust":       {"enabled", "gauge", "reference", "outlier_px", "prior_threshold_px"},
//     "pairs":        {"off_nadir_max_deg", "intersection_min_deg", "intersection_max_deg",
//                      "max_time_difference_days", "max_pairs_per_image", "max_pairs"},
//     "rectify":      {"tile", "overlap", "interpolation", "min_matches", "dem_margin_m"},
//     "match":        {"algo", "paths", "cost", "lr_check", "range_source", "range_margin", "tile"},
//     "dsm":          {"gsd_m", "statistic", "max_residual_px", "height_margin_m"},
//     "fuse":         {"min_count"},
//     "align":        {"max_shift_m", "clip_m", "cells", "min_height_m", "max_building_m"},
//     "ground_truth": {"lrrl_threshold_px", "max_gap_cells"},
//     "masks":        {"min_height_m", "max_building_m"},
//     "export":       {"kitti"},
//     "eval":         {"matchers"}
//   }
//
// Every stage key is optional; its defaults are the stage's own (taken
// from the libraries' Options structs) and `tessera run --print-config` writes them
// all. Relative paths are relative to the configuration file's folder; the
// resolved configuration holds absolute ones.
//
// Failure modes: a file that is not JSON, an unknown key, a value of the
// wrong type, a missing required key or an option out of range: InputError
// naming the file and the key's path ("run.json: match.paths = 6: must be
// 4 or 8"; "run.json: unknown key 'rectify.tiel' (known: dem_margin_m,
// interpolation, ...)"). Missing input files are reported by the stages that
// read them.
#pragma once

#include <nlohmann/json.hpp>

#include <array>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "tessera/stereo/align.hpp"
#include "tessera/stereo/bundle_adjust.hpp"
#include "tessera/stereo/chips.hpp"
#include "tessera/stereo/fuse.hpp"
#include "tessera/stereo/ground_truth.hpp"
#include "tessera/stereo/matcher.hpp"
#include "tessera/stereo/pair_selection.hpp"
#include "tessera/stereo/pairwise_dsm.hpp"
#include "tessera/stereo/rectify.hpp"

namespace tessera::stereo {

struct PipelineConfig {
  std::filesystem::path source;  // the configuration file (absolute)
  std::string name;
  std::vector<AoiImage> images;
  std::filesystem::path images_dir;  // when the images came from a folder
  // Full scenes instead of images: the chips stage cuts them to the AOI and
  // its chips are the images of every later stage (images is then empty).
  std::vector<AoiImage> scenes;
  std::filesystem::path scenes_dir;
  std::filesystem::path lidar;
  std::optional<std::array<double, 2>> height_range_m;
  std::filesystem::path dem;
  std::vector<std::array<double, 2>> aoi_lonlat;
  std::filesystem::path aoi_kml, truth;
  double gsd_m = 0;
  int utm_epsg = 0;

  struct Chips {
    i64 margin_px = ChipOptions{}.margin_px;
    std::string partial = "clip";  // a scene covering the AOI in part: clip or skip
  } chips;
  struct Toa {
    bool enabled = false;
  } toa;
  // The bundle adjustment of the RPC biases (bundle_adjust.hpp); when
  // enabled, every later stage uses the corrected RPCs.
  // Every image's keypoint grid (geometry/keypoint_grid.hpp), shared by
  // the adjustment's tie points and the rectification's tile matches.
  geometry::KeypointGridOptions keypoints;
  struct Adjust {
    bool enabled = true;
    std::string gauge = "reference";
    std::string reference;  // image id; empty: the first image
    double outlier_px = BundleAdjustOptions{}.outlier_px;
    double prior_threshold_px = BundleAdjustOptions{}.prior_threshold_px;
  } adjust;
  struct Pairs {
    PairSelectionOptions selection;
    int max_pairs = 0;  // 0: every selected pair; else the first (closest in time)
  } pairs;
  struct Rectify {
    i64 tile = RectifyOptions{}.tile, overlap = RectifyOptions{}.overlap;
    std::string interpolation = "bicubic";
    int min_matches = RectifyOptions{}.min_matches;
    double dem_margin_m = RectifyOptions{}.dem_margin_m;
  } rectify;
  struct Match {
    std::string algo = "sgm";  // or "mgm" (paths must be 8), "opencv-sgbm"
    int paths = SgmOptions{}.paths;
    std::string cost = "census";
    double lr_check = SgmOptions{}.lr_max_diff;
    std::string range_source = "coarse";  // coarse, matches or rpc (matcher.hpp RangeSource)
    int range_margin = MatcherOptions{}.range_margin;
    i64 tile = 500;
  } match;
  struct Dsm {
    double gsd_m = PairwiseDsmOptions{}.gsd_m;  // 0: each pair's reference ground sample
    std::string statistic = "median";
    double max_residual_px = PairwiseDsmOptions{}.max_residual_px;
    double height_margin_m = PairwiseDsmOptions{}.height_margin_m;
  } dsm;
  struct Fuse {
    int min_count = FuseOptions{}.min_count;
  } fuse;
  struct Align {
    double max_shift_m = AlignOptions{}.max_shift_m, clip_m = AlignOptions{}.clip_m;
    std::string cells = "auto";
    double min_height_m = BuildingMaskOptions{}.min_height_m;
    double max_building_m = BuildingMaskOptions{}.max_building_m;
  } align;
  struct GroundTruth {
    double lrrl_threshold_px = GroundTruthOptions{}.lrrl_threshold_px;
    int max_gap_cells = geometry::GapFillOptions{}.max_gap_cells;
  } ground_truth;
  struct Masks {
    double min_height_m = BuildingMaskOptions{}.min_height_m;
    double max_building_m = BuildingMaskOptions{}.max_building_m;
  } masks;
  struct Export {
    bool kitti = false;
  } export_;
  struct Eval {
    std::vector<std::string> matchers{"sgm"};
  } eval;

  // The resolved configuration: every key, defaults filled in, absolute
  // paths; parse_pipeline_config(to_json()) gives the same configuration.
  nlohmann::json to_json() const;
  // The options of one stage ("pairs", "rectify", ..., "eval") as to_json() holds them.
  nlohmann::json stage_options(const std::string& stage) const;
};

// `text_source` names the file in messages; relative paths resolve against `base_dir`.
PipelineConfig parse_pipeline_config(const nlohmann::json& j, const std::filesystem::path& base_dir,
                                     const std::string& text_source);
PipelineConfig read_pipeline_config(const std::filesystem::path& path);

}  // namespace tessera::stereo
