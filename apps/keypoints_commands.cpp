// tessera keypoints IMAGE --out FILE.kp: an image's SIFT keypoints window by
// window (thin front end over geometry::detect_keypoint_grid,
// keypoint_grid.hpp), the file `tessera run` detects once per image for
// every pair it is in; `tessera keypoints FILE.kp --info` reads one back and
// prints what it holds. Both print JSON.
#include <filesystem>
#include <iostream>

#include "commands.hpp"
#include "tessera/geometry/keypoint_grid.hpp"
#include "tessera/raster/gdal_io.hpp"

namespace tessera::app {

namespace {

nlohmann::json describe(const geometry::KeypointGrid& g) {
  return {{"width", g.width},
          {"height", g.height},
          {"window", g.options.window},
          {"margin", g.options.margin},
          {"max_keypoints_per_window", g.options.sift.max_keypoints},
          {"windows", g.windows.size()},
          {"keypoints", g.set.keypoints.size()}};
}

}  // namespace

void register_keypoints_commands(CLI::App& app) {
  auto* cmd = app.add_subcommand("keypoints", "SIFT keypoints of an image window by window, for every pair it is in");
  struct Args {
    std::string input, out;
    bool info = false;
    geometry::KeypointGridOptions options;
    EngineFlags engine;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("INPUT", a->input, "The image (band 1 is detected), or a keypoint file with --info")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--out", a->out, "The keypoint file to write")->check(non_empty_path());
  cmd->add_flag("--info", a->info, "INPUT is a keypoint file: print what it holds");
  cmd->add_option("--window", a->options.window, "Side of the windows (px, >= 64)")->capture_default_str();
  cmd->add_option("--margin", a->options.margin, "Pixels detected around each window (>= 0)")->capture_default_str();
  cmd->add_option("--max-keypoints", a->options.sift.max_keypoints, "Keypoints per window, strongest kept")
      ->capture_default_str();
  add_engine_flags(*cmd, a->engine);
  cmd->callback([a] {
    const Stopwatch watch;
    if (a->info == !a->out.empty()) fail_input("keypoints: give --out FILE (detect) or --info (read a keypoint file)");
    if (a->info) {
      std::cout << describe(geometry::read_keypoint_grid(a->input)).dump() << "\n";
      return;
    }
    if (a->options.window < 64) fail_input("--window ", a->options.window, ": must be >= 64 px");
    if (a->options.margin < 0) fail_input("--margin ", a->options.margin, ": must be >= 0 px");
    if (a->options.sift.max_keypoints < 1) fail_input("--max-keypoints ", a->options.sift.max_keypoints, ": must be >= 1");
    apply_gdal_process_settings(a->engine);
    check_outputs({a->input}, {a->out});
    const geometry::KeypointGrid g =
        geometry::detect_keypoint_grid(*raster::GdalSource::open(a->input), a->options, a->engine.stream(true));
    geometry::write_keypoint_grid(g, a->out);
    nlohmann::json j = describe(g);
    j["image"] = a->input;
    j["out"] = a->out;
    add_process_figures(j, a->engine, watch);
    std::cout << j.dump() << "\n";
  });
}

}  // namespace tessera::app
