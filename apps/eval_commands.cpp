// tessera eval DATASET --out DIR [--matchers sgm,mgm,opencv-sgbm] [--submission
// DIR ...] [--submission-sign -1]: matchers and submissions scored against a
// tessera export dataset's ground truth, by pair and by time-difference bin
// (thin front end over tessera::stereo::evaluate_dataset, dataset_eval.hpp):
// eval.json, eval.csv and figure10.svg in DIR; prints the per-bin table as
// one JSON line.
#include <iostream>
#include <sstream>

#include "commands.hpp"
#include "output_folder.hpp"
#include "tessera/core/atomic_file.hpp"
#include "tessera/core/error.hpp"
#include "tessera/core/timer.hpp"
#include "tessera/stereo/dataset_eval.hpp"

namespace tessera::app {

void register_eval_commands(CLI::App& app) {
  auto* cmd = app.add_subcommand("eval", "Score matchers and submissions on a benchmark dataset (bad-1, bad-2, density, MAE)");
  struct Args {
    std::string dataset, out, matchers = "sgm,opencv-sgbm";
    std::vector<std::string> submissions;
    double sign = 1;
    int margin = 4;
    EngineFlags engine;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("DATASET", a->dataset, "A `tessera export` dataset folder")->required()->check(CLI::ExistingDirectory);
  cmd->add_option("--out", a->out, "Output folder (created if missing)")->required()->check(non_empty_path());
  cmd->add_option("--matchers", a->matchers, "Matchers run here, comma-separated (sgm, mgm, opencv-sgbm; empty: none)")
      ->capture_default_str();
  cmd->add_option("--submission", a->submissions,
                  "A folder of disparity maps from any matcher, <pair id>.pfm|.tif|.png (repeatable; named by the folder)")
      ->check(CLI::ExistingDirectory);
  cmd->add_option("--submission-sign", a->sign, "1: maps hold x_sec - x_ref (ours); -1: x_ref - x_sec (Middlebury, KITTI)")
      ->capture_default_str();
  cmd->add_option("--range-margin", a->margin, "Pixels added to each pair's disparity range for the matchers run here")
      ->capture_default_str();
  add_engine_flags(*cmd, a->engine);
  cmd->callback([a] {
    std::vector<std::string> inputs{a->dataset};
    inputs.insert(inputs.end(), a->submissions.begin(), a->submissions.end());
    OutputFolder folder(a->out, inputs);
    const Stopwatch watch;
    apply_gdal_process_settings(a->engine);
    if (a->sign != 1 && a->sign != -1) fail_input("tessera eval: --submission-sign must be 1 or -1, got ", a->sign);
    stereo::DatasetEvalOptions o;
    o.matchers.clear();
    std::stringstream list(a->matchers);
    for (std::string m; std::getline(list, m, ',');)
      if (!m.empty()) o.matchers.push_back(m);
    for (const std::string& dir : a->submissions)
      o.submissions.push_back({std::filesystem::path(dir).filename().string(), dir, a->sign});
    o.range_margin_px = a->margin;
    o.stream = a->engine.stream(/*uses_gdal=*/true);
    const stereo::DatasetEvalSummary s = stereo::evaluate_dataset(a->dataset, a->out, o);
    nlohmann::json j = {{"by_time_difference", s.report["by_time_difference"]}, {"seconds", s.seconds}};
    add_process_figures(j, a->engine, watch);
    folder.commit();
    std::cout << j.dump() << "\n";
  });
}

}  // namespace tessera::app
