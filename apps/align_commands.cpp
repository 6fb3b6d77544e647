// tessera align LIDAR.tif FUSED.tif --out ALIGNED.tif: the translation that
// aligns a LiDAR DSM to the fused stereo DSM and the LiDAR moved by it onto
// the fused grid (thin front end over tessera::stereo::write_aligned_lidar,
// align.hpp); prints the summary as one JSON line and writes ALIGNED.json.
#include <iostream>

#include "commands.hpp"
#include "tessera/core/timer.hpp"
#include "tessera/core/units.hpp"
#include "tessera/stereo/align.hpp"

namespace tessera::app {

void register_align_commands(CLI::App& app) {
  auto* cmd = app.add_subcommand("align", "Align a LiDAR DSM to a fused DSM (dx, dy, dz) and resample it onto its grid");
  struct Args {
    std::string lidar, fused, out, cells = "auto";
    stereo::AlignOptions options;
    EngineFlags engine;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("LIDAR", a->lidar, "LiDAR DSM (a raster on a UTM grid) or LAS 1.2-1.4 point cloud")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--exclude-classes", a->options.las.exclude_classes, "LAS classes left out (default: 7,18, noise)")
      ->delimiter(',');
  cmd->add_option("FUSED", a->fused, "Fused stereo DSM (tessera fuse)")->required()->check(CLI::ExistingFile);
  cmd->add_option("--out", a->out, "Aligned LiDAR on the fused grid (float32 GeoTIFF)")->required()->check(non_empty_path());
  cmd->add_option("--max-shift", a->options.max_shift_m, "Horizontal search radius (m)")->capture_default_str();
  cmd->add_option("--clip", a->options.clip_m, "Truncation of the robust cost (m)")->capture_default_str();
  cmd->add_option("--samples", a->options.max_samples, "Cells the cost is evaluated on")->capture_default_str();
  cmd->add_option("--cells", a->cells,
                  "Cells that decide dx, dy: auto (the LiDAR's roofs when it has enough of them, else all), all, "
                  "buildings")
      ->capture_default_str();
  cmd->add_option("--min-height", a->options.buildings.min_height_m, "Roof mask: height above the ground model (m)")
      ->capture_default_str();
  cmd->add_option("--max-building", a->options.buildings.max_building_m, "Roof mask: widest building footprint (m)")
      ->capture_default_str();
  add_engine_flags(*cmd, a->engine);
  cmd->callback([a] {
    check_outputs({a->lidar, a->fused}, {a->out, std::filesystem::path(a->out).replace_extension(".json").string()});
    const Stopwatch watch;
    apply_gdal_process_settings(a->engine);
    stereo::AlignOptions o = a->options;
    o.cells = stereo::parse_align_cells(a->cells);
    o.stream = a->engine.stream(/*uses_gdal=*/true);
    const stereo::AlignSummary s = stereo::write_aligned_lidar(a->lidar, a->fused, a->out, o);
    nlohmann::json j = s.to_json();
    add_process_figures(j, a->engine, watch);
    std::cout << j.dump() << "\n";
  });
}

}  // namespace tessera::app
