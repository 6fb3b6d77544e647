// tessera export --out DATASET RECT_DIR TRUTH_DIR [RECT_DIR TRUTH_DIR ...]:
// the benchmark dataset from rectified pairs and their truth folders (thin
// front end over tessera::stereo::export_dataset, dataset.hpp); prints the
// pair ids and the time as one JSON line.
#include <iostream>

#include "commands.hpp"
#include "output_folder.hpp"
#include "tessera/core/atomic_file.hpp"
#include "tessera/core/error.hpp"
#include "tessera/core/timer.hpp"
#include "tessera/stereo/dataset.hpp"

namespace tessera::app {

void register_export_commands(CLI::App& app) {
  auto* cmd = app.add_subcommand("export", "Write the benchmark dataset from rectified pairs and their ground truth");
  struct Args {
    std::vector<std::string> folders;
    std::string out;
    bool kitti = false, float_pixels = false;
    EngineFlags engine;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("FOLDERS", a->folders,
                  "Per pair: its `tessera rectify` folder, then its truth folder (tessera truth, and tessera masks)")
      ->required()
      ->check(CLI::ExistingDirectory);
  cmd->add_option("--out", a->out, "The dataset folder (created if missing)")->required()->check(non_empty_path());
  cmd->add_flag("--kitti", a->kitti, "Also write KITTI-style 16-bit PNG disparities (1/256 px, with an offset)");
  cmd->add_flag("--float", a->float_pixels, "Rectified chips as float32 (reflectance images) instead of UInt16 (DN)");
  add_engine_flags(*cmd, a->engine);
  cmd->callback([a] {
    OutputFolder folder(a->out, a->folders);
    const Stopwatch watch;
    apply_gdal_process_settings(a->engine);
    if (a->folders.size() % 2 != 0)
      fail_input("tessera export: folders come in pairs (RECT_DIR TRUTH_DIR); got ", a->folders.size());
    std::vector<stereo::DatasetPair> pairs;
    for (std::size_t k = 0; k < a->folders.size(); k += 2) pairs.push_back({a->folders[k], a->folders[k + 1]});
    stereo::DatasetOptions o;
    o.kitti_png = a->kitti;
    o.float_pixels = a->float_pixels;
    o.threads = a->engine.stream(/*uses_gdal=*/true).resolved_threads();
    const stereo::DatasetSummary s = stereo::export_dataset(pairs, a->out, o);
    nlohmann::json j = {{"pairs", s.pair_ids}, {"dataset", a->out}, {"seconds", s.seconds}};
    add_process_figures(j, a->engine, watch);
    folder.commit();
    std::cout << j.dump() << "\n";
  });
}

}  // namespace tessera::app
