// tessera lidar POINTS.las --out DSM.tif (--like GRID.tif | --gsd M): a LAS
// point cloud rasterized by the highest point per cell (thin front end over
// tessera::stereo::write_las_dsm, las.hpp); prints the summary as one JSON
// line and writes DSM.json.
#include <iostream>

#include "commands.hpp"
#include "tessera/core/error.hpp"
#include "tessera/stereo/las.hpp"

namespace tessera::app {

void register_lidar_commands(CLI::App& app) {
  auto* cmd = app.add_subcommand("lidar", "Rasterize a LAS point cloud: the highest point per cell of a UTM grid");
  struct Args {
    std::string points, out, like;
    double gsd = 0;
    stereo::LasRasterOptions options;
    i64 band_rows = 256;
    EngineFlags engine;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("POINTS", a->points, "LAS 1.2-1.4 point cloud (LAZ: decompress it first)")->required()->check(CLI::ExistingFile);
  cmd->add_option("--out", a->out, "Output DSM GeoTIFF (float32, NaN nodata)")->required()->check(non_empty_path());
  auto* like = cmd->add_option("--like", a->like, "Use the grid of this raster (e.g. the fused DSM)")->check(CLI::ExistingFile);
  cmd->add_option("--gsd", a->gsd, "Or: cells of this size (m) over the cloud's bounds")
      ->check(CLI::PositiveNumber)
      ->excludes(like);
  cmd->add_option("--exclude-classes", a->options.exclude_classes, "Classes left out (default: 7,18, noise)")->delimiter(',');
  cmd->add_option("--rows", a->band_rows, "Grid rows per band (the file is read once per band)")->capture_default_str();
  add_engine_flags(*cmd, a->engine);
  cmd->callback([a] {
    check_outputs({a->points, a->like}, {a->out, std::filesystem::path(a->out).replace_extension(".json").string()});
    const Stopwatch watch;
    apply_gdal_process_settings(a->engine);
    geometry::DsmGrid grid;
    if (!a->like.empty()) grid = geometry::read_dsm_grid(a->like);
    else if (a->gsd > 0) grid = stereo::las_grid(stereo::read_las_header(a->points), a->gsd);
    else fail_input("lidar: give the grid with --like GRID.tif or a cell size with --gsd M");
    stereo::LasRasterOptions o = a->options;
    o.stream = a->engine.stream(/*uses_gdal=*/true);
    o.stream.tile_height = a->band_rows;
    const stereo::LasRasterSummary s = stereo::write_las_dsm(a->points, grid, a->out, o);
    nlohmann::json j = s.to_json();
    add_process_figures(j, a->engine, watch);
    std::cout << j.dump() << "\n";
  });
}

}  // namespace tessera::app
