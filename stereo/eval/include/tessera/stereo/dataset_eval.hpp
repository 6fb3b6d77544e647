// Matchers scored on a benchmark dataset (tessera export's layout,
// dataset.hpp): per pair and per matcher, disparity_scores.hpp's figures
// against the ground truth D_b, overall and inside the building mask; across
// pairs, per matcher and per time-difference bin (the paper's figure 10).
//
// Matchers: ours ("sgm", "mgm") and OpenCV's StereoSGBM ("opencv-sgbm") run here on
// the dataset's rectified chips, over the pair's disparity range (meta.json)
// widened by range_margin_px on both sides, the range a benchmark states as
// Middlebury states ndisp; and any number of submissions: a folder of
// disparity maps made by any matcher, one per pair named by pair id
// (<id>.pfm, <id>.tif or <id>.png (16-bit, value / 256, 0 invalid, as
// KITTI)), in our convention (D = x_sec - x_ref) or, with sign -1, in
// Middlebury's and KITTI's (x_ref - x_sec). A pair missing from a
// submission is scored as all holes (and counted).
//
// Each pair's row carries its rectification error (meta.json's, from
// rect_eval.json) beside the scores.
// Aggregates pool the pixel counts of a bin's pairs (bad-1 over all their
// truth pixels), and give the mean of the pairs' bad-1 beside.
// Files in out_dir: eval.json (everything), eval.csv (one row per pair and
// matcher), figure10.svg (bad-1 by time-difference bin per matcher).
// Failure modes: a dataset without pairs.json, an unknown matcher name, a
// submission map of the wrong size: InputError naming the file.
#pragma once

#include <nlohmann/json.hpp>

#include <filesystem>
#include <string>
#include <vector>

#include "tessera/core/stream.hpp"

namespace tessera::stereo {

struct Submission {
  std::string name;               // as it appears in the tables
  std::filesystem::path dir;
  double sign = 1;                // -1: maps hold x_ref - x_sec
};

struct DatasetEvalOptions {
  std::vector<std::string> matchers{"sgm", "opencv-sgbm"};  // run here; may be empty
  std::vector<Submission> submissions;
  int range_margin_px = 4;
  StreamOptions stream;
};

struct DatasetEvalSummary {
  nlohmann::json report;  // eval.json
  double seconds = 0;
};

DatasetEvalSummary evaluate_dataset(const std::filesystem::path& dataset_dir, const std::filesystem::path& out_dir,
                                    const DatasetEvalOptions& options);

// The same in two steps, so that pairs can be evaluated apart (tessera run
// shares them among processes): evaluate_dataset_pair scores one pair (its
// matchers' scratch disparities in scratch_dir), pool_dataset_evaluation pools
// every pair's, in the dataset's pair order, into the files above, the bytes
// evaluate_dataset writes.
struct PairEvaluation {
  std::string pair;
  nlohmann::json rows;         // the pair's rows of eval.json's per_pair
  std::string csv;             // its lines of eval.csv
  nlohmann::json pooled;       // per matcher: its bin and the exact counts the bins pool
  i64 submission_missing = 0;  // submissions without a map of this pair
  nlohmann::json to_json() const;
  static PairEvaluation from_json(const nlohmann::json& j);  // throws json exceptions
};
PairEvaluation evaluate_dataset_pair(const std::filesystem::path& dataset_dir, const std::string& pair_id,
                                     const std::filesystem::path& scratch_dir, const DatasetEvalOptions& options);
// The file form (tessera run's scores/<pair>.json): InputError naming a file that is not one.
PairEvaluation read_pair_evaluation(const std::filesystem::path& file);
DatasetEvalSummary pool_dataset_evaluation(const std::filesystem::path& dataset_dir,
                                           const std::vector<PairEvaluation>& evaluated,
                                           const std::filesystem::path& out_dir, const DatasetEvalOptions& options);

}  // namespace tessera::stereo
