// tessera truth RECT_DIR LIDAR.tif --out DIR: the ground-truth disparities of
// a rectified pair (a `tessera rectify` folder) from an aligned LiDAR DSM
// (thin front end over tessera::stereo::write_ground_truth, ground_truth.hpp):
// disp_ref.tif, disp_sec.tif, dy_ref.tif, dy_sec.tif, lrrl_ref.tif,
// lrrl_sec.tif and truth.json in DIR; with --points CSV, the truth against
// those tie points (tie_points.hpp) in tie_points.json; prints the summary as
// one JSON line.
#include <iostream>

#include "commands.hpp"
#include "output_folder.hpp"
#include "tessera/core/atomic_file.hpp"
#include "tessera/core/timer.hpp"
#include "tessera/stereo/ground_truth.hpp"
#include "tessera/stereo/rectified_pair.hpp"
#include "tessera/stereo/tie_points.hpp"

namespace tessera::app {

void register_truth_commands(CLI::App& app) {
  auto* cmd = app.add_subcommand("truth", "Ground-truth disparities of a rectified pair from an aligned LiDAR DSM");
  struct Args {
    std::string rect_dir, lidar, out, points;
    stereo::GroundTruthOptions options;
    EngineFlags engine;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("RECT_DIR", a->rect_dir, "A `tessera rectify` output folder")->required()->check(CLI::ExistingDirectory);
  cmd->add_option("LIDAR", a->lidar, "The aligned LiDAR DSM (tessera align), a raster on a UTM grid")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--out", a->out, "Output folder (created if missing)")->required()->check(non_empty_path());
  cmd->add_option("--lrrl", a->options.lrrl_threshold_px, "LRRL check: largest |D_b - D_m| kept (px)")
      ->capture_default_str();
  cmd->add_option("--check-exact", a->options.exact_check_rays,
                  "Also cast this many reference rays with exact ray casting and report the agreement and both speeds")
      ->capture_default_str();
  cmd->add_option("--points", a->points,
                  "Tie points CSV (x_ref, y_ref, x_sec, y_sec in the unrectified images) to check the truth against")
      ->check(CLI::ExistingFile);
  cmd->add_option("--max-gap", a->options.gaps.max_gap_cells, "LiDAR gaps bridged up to this many cells")
      ->capture_default_str();
  add_engine_flags(*cmd, a->engine);
  cmd->callback([a] {
    {
      std::vector<std::string> outputs;
      for (const char* name : {"disp_ref.tif", "disp_sec.tif", "dy_ref.tif", "dy_sec.tif", "lrrl_ref.tif",
                               "lrrl_sec.tif", "truth.json", "tie_points.json"})
        outputs.push_back((std::filesystem::path(a->out) / name).string());
      check_outputs({a->lidar, a->points}, outputs);
    }
    OutputFolder folder(a->out, {a->rect_dir, a->lidar, a->points});
    const Stopwatch watch;
    apply_gdal_process_settings(a->engine);
    stereo::GroundTruthOptions o = a->options;
    o.stream = a->engine.stream(/*uses_gdal=*/true);
    const stereo::RectifiedPair pair = stereo::read_rectified_pair(a->rect_dir);
    const std::vector<stereo::TiePoint> points =
        a->points.empty() ? std::vector<stereo::TiePoint>{} : stereo::read_tie_points(a->points);
    const stereo::GroundTruthSummary s = stereo::write_ground_truth(pair, a->lidar, a->out, o);
    std::cerr << s.brief() << "\n";
    nlohmann::json j = s.to_json();
    if (!points.empty()) {
      const stereo::TiePointCheck c = stereo::check_tie_points(pair, std::filesystem::path(a->out) / "disp_ref.tif", points);
      j["tie_points"] = c.to_json();
      write_file_atomically(std::filesystem::path(a->out) / "tie_points.json", c.to_json().dump(2) + "\n");
    }
    add_process_figures(j, a->engine, watch);
    folder.commit();
    std::cout << j.dump() << "\n";
  });
}

}  // namespace tessera::app
