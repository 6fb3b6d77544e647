// tessera chips IMAGES... --aoi AOI.kml --out DIR: the window of every scene
// that covers the AOI polygon, cut out with its RPC moved to the chip (thin
// front end over tessera::stereo::cut_chips, chips.hpp): each argument an
// image with an RPC or a folder of them; writes DIR/<id>.tif, <id>_RPC.TXT,
// <id>.IMD and DIR/chips.json, and prints one line per image.
#include <filesystem>
#include <iostream>

#include "aoi_arguments.hpp"
#include "commands.hpp"
#include "output_folder.hpp"
#include "tessera/raster/aoi_polygon.hpp"
#include "tessera/stereo/chips.hpp"

namespace tessera::app {

void register_chips_commands(CLI::App& app) {
  auto* cmd = app.add_subcommand("chips", "Cut AOI chips from full scenes (windowed reads, RPC moved to the chip)");
  struct Args {
    std::vector<std::string> inputs;
    std::string aoi, out, dem, partial = "clip";
    std::vector<double> height_range;
    stereo::ChipOptions options;
    EngineFlags engine;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("IMAGES", a->inputs, "Scenes with RPCs, or folders of them (.tif, .ntf)")->required();
  cmd->add_option("--aoi", a->aoi, "The AOI polygon (KML, GeoJSON, any OGR vector format)")->required();
  cmd->add_option("--out", a->out, "Output folder")->required()->check(non_empty_path());
  add_height_options(*cmd, a->height_range, a->dem);
  cmd->add_option("--margin", a->options.margin_px, "Pixels around the projected AOI")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  cmd->add_option("--partial", a->partial, "An image covering the AOI in part: clip or skip")->capture_default_str();
  add_engine_flags(*cmd, a->engine);
  cmd->callback([a] {
    apply_gdal_process_settings(a->engine);
    const std::vector<stereo::AoiImage> images = aoi_images(a->inputs);
    std::tie(a->options.height_min, a->options.height_max) = scene_heights("chips", a->height_range, a->dem);
    a->options.partial = stereo::parse_partial_cover(a->partial);
    a->options.stream = a->engine.stream(true);
    std::vector<std::string> in_names{a->aoi, a->dem}, out_names{(std::filesystem::path(a->out) / "chips.json").string()};
    for (const auto& image : images) {
      const std::string id = image.id.empty() ? image.image.stem().string() : image.id;
      in_names.push_back(image.image.string());
      for (const char* suffix : {".tif", "_RPC.TXT", ".IMD"})
        out_names.push_back((std::filesystem::path(a->out) / (id + suffix)).string());
    }
    check_outputs(in_names, out_names);
    const auto polygon = raster::read_aoi_polygon(a->aoi);
    std::filesystem::create_directories(a->out);
    OutputFolder folder(a->out, in_names);
    const auto results = stereo::cut_chips(images, polygon, a->out, a->options);
    int cut = 0;
    for (const auto& r : results) {
      if (r.skipped.empty()) {
        ++cut;
        std::cout << "  " << r.id << ": window " << r.window << (r.clipped ? " (clipped to the image)" : "") << " -> "
                  << r.chip.string() << "\n";
      } else {
        std::cout << "  " << r.id << ": skipped, " << r.skipped << "\n";
      }
    }
    folder.commit();
    std::cout << cut << " chips of " << results.size() << " images -> " << a->out << "\n";
  });
}

}  // namespace tessera::app
