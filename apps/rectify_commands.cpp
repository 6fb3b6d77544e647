// tessera rectify REF SEC --out DIR: tile-to-chip stereo rectification of a
// pair of images with RPCs (stereo/rectify.hpp), with the paper's accuracy
// evaluation. Prints the summary line; the files are listed in rectify.hpp.
#include <filesystem>
#include <iostream>

#include "aoi_arguments.hpp"
#include "commands.hpp"
#include "output_folder.hpp"
#include "tessera/core/atomic_file.hpp"
#include "tessera/core/error.hpp"
#include "tessera/geometry/rpc.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "tessera/stereo/rectify.hpp"

namespace tessera::app {

void register_rectify_commands(CLI::App& app) {
  auto* cmd = app.add_subcommand("rectify", "Stereo-rectify a pair of images with RPCs (tile-to-chip)");
  struct Args {
    std::string ref, sec, out;
    i64 tile = 500, overlap = 50;
    std::vector<double> height_range;
    std::string dem;
    double dem_margin = 10;
    std::string interp = "bicubic";
    int min_matches = 20;
    EngineFlags engine;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("REF", a->ref, "Reference image with an RPC (GeoTIFF tags, .RPB, _RPC.TXT)")->required();
  cmd->add_option("SEC", a->sec, "Secondary image with an RPC")->required();
  cmd->add_option("--out", a->out, "Output folder")->required()->check(non_empty_path());
  cmd->add_option("--tile", a->tile, "Tile side on the reference (pixels)")->check(tile_side())->capture_default_str();
  cmd->add_option("--overlap", a->overlap, "Overlap added on every side of a tile (pixels)")->capture_default_str();
  auto* range = cmd->add_option("--height-range", a->height_range,
                                "MIN MAX heights of the scene (m above the WGS84 ellipsoid)")
                    ->expected(2);
  auto* dem = cmd->add_option("--dem", a->dem,
                              "DEM (georeferenced, heights above the ellipsoid): per-tile height ranges")
                  ->check(CLI::ExistingFile);
  cmd->add_option("--dem-margin", a->dem_margin, "Metres added to the DEM's heights on both sides")
      ->capture_default_str();
  range->excludes(dem);
  cmd->add_option("--interp", a->interp, "Resampling: bilinear or bicubic")->capture_default_str();
  cmd->add_option("--min-matches", a->min_matches, "SIFT matches a tile needs before it borrows or falls back")
      ->capture_default_str();
  add_engine_flags(*cmd, a->engine);
  cmd->callback([a]() {
    {
      std::vector<std::string> outputs;
      for (const auto& f : stereo::rectify_outputs(a->out)) outputs.push_back(f.string());
      check_outputs({a->ref, a->sec, a->dem}, outputs);
    }
    OutputFolder folder(a->out, {a->ref, a->sec, a->dem});
    stereo::RectifyOptions o;
    o.tile = a->tile;
    o.overlap = a->overlap;
    if (!a->dem.empty()) {
      o.dem = a->dem;
      o.dem_margin_m = a->dem_margin;
      const auto [lo, hi] = stereo::dem_height_range(a->dem);
      o.height_min = lo - a->dem_margin;
      o.height_max = hi + a->dem_margin;
    } else {
      std::tie(o.height_min, o.height_max) = scene_heights("rectify", a->height_range, a->dem);
    }
    o.min_matches = a->min_matches;
    o.interpolation = raster::parse_interpolation(a->interp);
    apply_gdal_process_settings(a->engine);
    o.stream = a->engine.stream(/*uses_gdal=*/true);
    auto ref_pixels = raster::GdalSource::open(a->ref);
    auto sec_pixels = raster::GdalSource::open(a->sec);
    for (const auto& [name, pixels] : {std::pair{a->ref, ref_pixels.get()}, std::pair{a->sec, sec_pixels.get()}}) {
      const RasterInfo info = pixels->info();
      if (info.bands != 1)
        fail_input(name, ": has ", info.bands, " bands; rectify reads single-band (panchromatic) images: take one "
                   "band first, e.g. gdal_translate -b 1 ", name, " band1.tif");
      if (info.width < kMinTileSide || info.height < kMinTileSide)
        fail_input(name, ": is ", info.width, " x ", info.height, " pixels; rectify needs at least ", kMinTileSide,
                   " x ", kMinTileSide);
    }
    // pair.json records the images by absolute path: later stages find their .IMD beside them.
    stereo::StereoImage ref{ref_pixels.get(), geometry::read_rpc(a->ref), std::filesystem::absolute(a->ref).string()};
    stereo::StereoImage sec{sec_pixels.get(), geometry::read_rpc(a->sec), std::filesystem::absolute(a->sec).string()};
    const stereo::RectifySummary s = stereo::rectify_pair(ref, sec, o, a->out);
    folder.commit();
    std::cout << s.brief() << "\n";
  });
}

}  // namespace tessera::app
