// `tessera synth --out DIR [--size 5000] [--images 6] [--seed 1] [--gsd 0.3]
//  [--lon LON --lat LAT] [--tile 500] [--memory 512M] [--threads 0]`:
// writes a synthetic AOI with exact truth (stereo::write_synthetic_aoi; the
// layout is described in stereo/synthetic_aoi.hpp): rendered images with
// biased RPCs and .IMD files, aoi.kml, lidar.tif, truth/ and aoi.json.
// Prints a one-line summary; exits non-zero on any error.
#include <cstdio>
#include <memory>
#include <string>

#include "commands.hpp"
#include "output_folder.hpp"
#include "tessera/core/atomic_file.hpp"
#include "tessera/stereo/synthetic_aoi.hpp"

namespace tessera::app {

namespace {
struct SynthArgs {
  std::string out;
  stereo::SyntheticAoiOptions options;
  i64 tile = 500;
  EngineFlags engine;
};
}  // namespace

void register_synth_commands(CLI::App& app) {
  auto args = std::make_shared<SynthArgs>();
  auto* cmd = app.add_subcommand("synth", "Write a synthetic AOI (images, RPCs, IMD, KML, LiDAR, truth, config)");
  cmd->add_option("--out", args->out, "Output folder (created if missing)")->required()->check(non_empty_path());
  cmd->add_option("--size", args->options.size, "AOI and image side in pixels")->capture_default_str();
  cmd->add_option("--images", args->options.images, "Number of images")->capture_default_str();
  cmd->add_option("--seed", args->options.seed, "Seed: the same seed gives the same AOI")->capture_default_str();
  cmd->add_option("--gsd", args->options.gsd_m, "Ground sample distance at nadir and DSM cell (m)")
      ->capture_default_str();
  cmd->add_option("--lon", args->options.centre_lon_deg, "AOI centre longitude (deg)")->capture_default_str();
  cmd->add_option("--lat", args->options.centre_lat_deg, "AOI centre latitude (deg)")->capture_default_str();
  cmd->add_option("--lidar-noise", args->options.lidar_noise_m, "LiDAR height noise (m, 1 sigma)")
      ->capture_default_str();
  cmd->add_flag("--no-bias{false}", args->options.inject_bias,
               "Write the true RPCs, without the injected biases (truth.json records it)");
  cmd->add_flag("--no-points{false}", args->options.write_points,
               "Skip truth/points_<id>.tif (each image's exact surface points, 24 bytes a pixel)");
  cmd->add_option("--tile", args->tile, "Tile side in pixels")->check(tile_side())->capture_default_str();
  add_engine_flags(*cmd, args->engine);
  cmd->callback([args] {
    OutputFolder folder(args->out, {});
    stereo::SyntheticAoiOptions o = args->options;
    o.out_dir = args->out;
    apply_gdal_process_settings(args->engine);
    o.stream = args->engine.stream(/*uses_gdal=*/true);
    o.stream.tile_width = o.stream.tile_height = args->tile;
    const stereo::SyntheticAoiSummary s = stereo::write_synthetic_aoi(o);
    folder.commit();
    std::printf("%s\n", s.brief().c_str());
  });
}

}  // namespace tessera::app
