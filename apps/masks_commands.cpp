// tessera masks LIDAR.tif RECT_DIR --out DIR: building masks of the aligned
// LiDAR carried into every view of a rectified pair along the ground truth's
// rays (thin front end over tessera::stereo::write_masks, truth_masks.hpp):
// building_mask.tif (LiDAR grid), mask_ref.tif, mask_sec.tif (rectified),
// mask_ref_image.tif, mask_sec_image.tif (unrectified) and masks.json in DIR;
// prints the summary as one JSON line.
#include <iostream>

#include "commands.hpp"
#include "output_folder.hpp"
#include "tessera/core/atomic_file.hpp"
#include "tessera/core/timer.hpp"
#include "tessera/stereo/rectified_pair.hpp"
#include "tessera/stereo/truth_masks.hpp"

namespace tessera::app {

void register_masks_commands(CLI::App& app) {
  auto* cmd = app.add_subcommand("masks", "Building masks of an aligned LiDAR DSM in every view of a rectified pair");
  struct Args {
    std::string lidar, rect_dir, out, user_mask;
    stereo::MaskOptions options;
    EngineFlags engine;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("LIDAR", a->lidar, "The aligned LiDAR DSM (tessera align), a raster on a UTM grid")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("RECT_DIR", a->rect_dir, "A `tessera rectify` output folder")->required()->check(CLI::ExistingDirectory);
  cmd->add_option("--out", a->out, "Output folder (created if missing)")->required()->check(non_empty_path());
  cmd->add_option("--mask", a->user_mask,
                  "A building mask on the LiDAR's grid (nonzero = building) used instead of the classification")
      ->check(CLI::ExistingFile);
  cmd->add_option("--min-height", a->options.buildings.min_height_m, "Buildings: height above the ground model (m)")
      ->capture_default_str();
  cmd->add_option("--max-building", a->options.buildings.max_building_m, "Buildings: widest footprint (m)")
      ->capture_default_str();
  cmd->add_option("--max-curvature", a->options.buildings.max_curvature,
                  "Buildings: largest smaller principal curvature of a roof (1/m); tree crowns curve more")
      ->capture_default_str();
  add_engine_flags(*cmd, a->engine);
  cmd->callback([a] {
    {
      std::vector<std::string> outputs;
      for (const char* name : {"building_mask.tif", "mask_ref.tif", "mask_sec.tif", "mask_ref_image.tif",
                               "mask_sec_image.tif", "masks.json"})
        outputs.push_back((std::filesystem::path(a->out) / name).string());
      check_outputs({a->lidar, a->user_mask}, outputs);
    }
    OutputFolder folder(a->out, {a->rect_dir, a->lidar, a->user_mask});
    const Stopwatch watch;
    apply_gdal_process_settings(a->engine);
    stereo::MaskOptions o = a->options;
    o.user_mask = a->user_mask;
    o.stream = a->engine.stream(/*uses_gdal=*/true);
    const stereo::MaskSummary s = stereo::write_masks(stereo::read_rectified_pair(a->rect_dir), a->lidar, a->out, o);
    std::cerr << s.brief() << "\n";
    nlohmann::json j = s.to_json();
    add_process_figures(j, a->engine, watch);
    folder.commit();
    std::cout << j.dump() << "\n";
  });
}

}  // namespace tessera::app
