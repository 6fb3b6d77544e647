// tessera dsm RECT_DIR DISPARITY.tif --out DSM.tif: the pairwise DSM of a
// rectified pair (thin front end over tessera::stereo::write_pairwise_dsm,
// pairwise_dsm.hpp). RECT_DIR is a `tessera rectify` output folder: its
// pair.json names the images and holds the RPCs, so nothing else is needed.
// Writes DSM.tif (float32 GeoTIFF on a UTM grid, NaN nodata), DSM.json (the
// summary, also printed) and with --counts the points per cell.
#include <iostream>

#include "commands.hpp"
#include "tessera/core/error.hpp"
#include "tessera/core/timer.hpp"
#include "tessera/core/units.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "tessera/stereo/hillshade.hpp"
#include "tessera/stereo/pairwise_dsm.hpp"

namespace tessera::app {

void register_dsm_commands(CLI::App& app) {
  auto* cmd = app.add_subcommand("dsm", "Pairwise DSM of a rectified pair: triangulate the disparities, rasterize on UTM");
  struct Args {
    std::string rect_dir, disparity, out, counts, like, mask, hillshade, points, statistic = "median";
    double gsd = 0, max_residual = 0, height_margin = 0;
    std::vector<double> mask_values;
    i64 tile = 500, fill_holes = 0;
    bool cog = false;
    EngineFlags engine;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("RECT_DIR", a->rect_dir, "A `tessera rectify` output folder")->required();
  cmd->add_option("DISPARITY", a->disparity, "Disparity of its rectified pair (D = x_sec - x_ref, NaN invalid)")
      ->required();
  cmd->add_option("--out", a->out, "Output DSM GeoTIFF (float32, NaN nodata)")->required()->check(non_empty_path());
  auto* gsd = cmd->add_option("--gsd", a->gsd, "Cell size in metres (default: the reference image's ground sample)");
  cmd->add_option("--like", a->like, "Use the grid (UTM zone, origin, cells, size) of this raster")
      ->check(CLI::ExistingFile)
      ->excludes(gsd);
  cmd->add_option("--stat", a->statistic, "Height of a cell from its points: median or max")->capture_default_str();
  cmd->add_option("--max-residual", a->max_residual,
                  "Drop points whose ray residual exceeds this (px); 0: from the residual distribution; < 0: keep all")
      ->capture_default_str();
  cmd->add_option("--height-margin", a->height_margin,
                  "Metres added to both ends of the pair's height range (points outside it are dropped)")
      ->capture_default_str();
  auto* mask = cmd->add_option("--mask", a->mask, "Mask raster on a UTM grid: points on its marked cells are dropped")
                   ->check(CLI::ExistingFile);
  cmd->add_option("--mask-values", a->mask_values, "Mask values that drop a point (default: any nonzero value)")
      ->delimiter(',')
      ->needs(mask);
  cmd->add_option("--counts", a->counts, "Also write the kept points per cell (uint16 GeoTIFF)");
  cmd->add_option("--fill-holes", a->fill_holes, "Fill holes of fewer cells than this (0: none)")
      ->capture_default_str();
  cmd->add_option("--hillshade", a->hillshade, "Also write a hillshade PNG quicklook of the DSM");
  cmd->add_option("--points", a->points, "Also write the kept points as a binary PLY (x, y, z, residual)");
  cmd->add_option("--tile", a->tile, "DSM tile side in cells")->check(tile_side())->capture_default_str();
  cmd->add_flag("--cog", a->cog, "Write Cloud Optimized GeoTIFFs (with overviews)");
  add_engine_flags(*cmd, a->engine);
  cmd->callback([a] {
    check_outputs({a->disparity, a->like, a->mask},
                  {a->out, std::filesystem::path(a->out).replace_extension(".json").string(), a->counts, a->hillshade,
                   a->points});
    const Stopwatch watch;
    apply_gdal_process_settings(a->engine);
    stereo::PairwiseDsmOptions o;
    o.stream = a->engine.stream(/*uses_gdal=*/true);
    o.cog = a->cog;
    o.stream.tile_width = o.stream.tile_height = a->tile;
    o.gsd_m = a->gsd;
    if (!a->like.empty()) o.grid = geometry::read_dsm_grid(a->like);
    o.statistic = stereo::parse_cell_statistic(a->statistic);
    o.max_residual_px = a->max_residual;
    o.height_margin_m = a->height_margin;
    o.fill_holes_cells = a->fill_holes;
    o.points_ply = a->points;
    std::unique_ptr<raster::GdalSource> mask_source;
    if (!a->mask.empty()) {
      mask_source = raster::GdalSource::open(a->mask);
      o.mask = mask_source.get();
      o.mask_grid = geometry::read_dsm_grid(a->mask);
      o.mask_values = a->mask_values;
    }
    const stereo::RectifiedPair pair = stereo::read_rectified_pair(a->rect_dir);
    const stereo::PairwiseDsmSummary s = stereo::write_pairwise_dsm(pair, a->disparity, a->out, a->counts, o);
    if (!a->hillshade.empty()) {
      const auto dsm = raster::GdalSource::open(a->out);
      stereo::write_hillshade_png(*dsm, s.grid.dx, s.grid.dy, a->hillshade, o.stream);
    }
    nlohmann::json j = s.to_json();
    add_process_figures(j, a->engine, watch);
    j.erase("residual_px");  // the histogram is in DSM.json; the line keeps the figures
    j["residual_px"] = {{"threshold", s.residual_threshold_px}, {"median", s.residual_median_px},
                        {"nmad", s.residual_nmad_px}, {"p95", s.residual_p95_px}};
    std::cout << j.dump() << "\n";
  });
}

}  // namespace tessera::app
