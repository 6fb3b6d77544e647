// tessera toa IMAGE --out OUT.tif [--imd IMD]: top-of-atmosphere reflectance
// of a WorldView-2/3 image (thin front end over
// tessera::stereo::write_toa_reflectance, toa.hpp): the calibration from its
// .IMD (beside the image unless --imd names one), float32 GeoTIFF out (with
// the image's georeferencing and RPC), the coefficients and per-band figures
// printed as JSON.
#include <filesystem>
#include <iostream>

#include "commands.hpp"
#include "tessera/core/atomic_file.hpp"
#include "tessera/stereo/toa.hpp"

namespace tessera::app {

void register_toa_commands(CLI::App& app) {
  auto* cmd = app.add_subcommand("toa", "Top-of-atmosphere reflectance of a WorldView-2/3 image (from its .IMD)");
  struct Args {
    std::string image, out, imd;
    EngineFlags engine;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("IMAGE", a->image, "Image (DN) with its .IMD beside it")->required()->check(CLI::ExistingFile);
  cmd->add_option("--out", a->out, "Output reflectance GeoTIFF (float32)")->required()->check(non_empty_path());
  cmd->add_option("--imd", a->imd, "The .IMD (default: the image's name with .IMD)")->check(CLI::ExistingFile);
  add_engine_flags(*cmd, a->engine);
  cmd->callback([a] {
    const Stopwatch watch;
    apply_gdal_process_settings(a->engine);
    std::filesystem::path imd = a->imd;
    if (imd.empty()) {
      imd = std::filesystem::path(a->image).replace_extension(".IMD");
      if (!std::filesystem::exists(imd))
        fail_input(a->image, ": no .IMD beside it (", imd.string(), "); name one with --imd");
    }
    check_outputs({a->image, imd.string()}, {a->out});
    const stereo::ToaImageResult r = stereo::write_toa_image(a->image, imd, a->out, a->engine.stream(true));
    nlohmann::json j = {{"image", a->image}, {"imd", imd.string()}, {"out", a->out}, {"bands", r.to_json()}};
    add_process_figures(j, a->engine, watch);
    std::cout << j.dump() << "\n";
  });
}

}  // namespace tessera::app
