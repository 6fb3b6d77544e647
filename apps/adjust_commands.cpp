// tessera adjust IMAGES... --out DIR: the bundle adjustment of the images'
// RPC biases (thin front end over tessera::stereo::bundle_adjust,
// bundle_adjust.hpp): each argument an image with an RPC or a folder of
// them; writes DIR/adjust.json (biases, residuals per image and pair before
// and after), DIR/rpcs.json (the corrected RPCs) and DIR/<id>.RPB per
// image, and prints the summary as JSON.
#include <filesystem>
#include <iostream>

#include "aoi_arguments.hpp"
#include "commands.hpp"
#include "output_folder.hpp"
#include "tessera/core/atomic_file.hpp"
#include "tessera/geometry/rpc.hpp"
#include "tessera/stereo/bundle_adjust.hpp"

namespace tessera::app {

void register_adjust_commands(CLI::App& app) {
  auto* cmd = app.add_subcommand("adjust", "Bundle adjustment of the images' RPC biases from tie points (Ceres)");
  struct Args {
    std::vector<std::string> inputs;
    std::string out, dem, gauge = "reference", reference;
    std::vector<double> height_range;
    stereo::BundleAdjustOptions options;
    EngineFlags engine;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("IMAGES", a->inputs, "Images with RPCs, or folders of them (.tif, .ntf)")->required();
  cmd->add_option("--out", a->out, "Output folder (adjust.json, rpcs.json, <id>.RPB)")->required()->check(non_empty_path());
  add_height_options(*cmd, a->height_range, a->dem);
  cmd->add_option("--gauge", a->gauge, "reference (one image's bias held at 0) or zero-mean")->capture_default_str();
  cmd->add_option("--reference", a->reference, "Id of the reference image (default: the first)");
  cmd->add_option("--window", a->options.keypoints.window, "Side of the keypoint windows (px)")->capture_default_str();
  cmd->add_option("--keypoints", a->options.keypoints.sift.max_keypoints, "Keypoints per window, strongest kept")
      ->capture_default_str();
  cmd->add_option("--prior-threshold", a->options.prior_threshold_px,
                  "Epipolar band around the RPCs' prediction (px; must cover the biases)")
      ->capture_default_str();
  cmd->add_option("--outlier", a->options.outlier_px, "Residual beyond which an observation is dropped (px)")
      ->capture_default_str();
  add_engine_flags(*cmd, a->engine);
  cmd->callback([a] {
    const Stopwatch watch;
    apply_gdal_process_settings(a->engine);
    const std::vector<stereo::AoiImage> found = aoi_images(a->inputs);
    std::tie(a->options.height_min, a->options.height_max) = scene_heights("adjust", a->height_range, a->dem);
    std::vector<stereo::AdjustImage> images;
    std::vector<std::string> in_names{a->dem}, out_names{(std::filesystem::path(a->out) / "adjust.json").string(),
                                                         (std::filesystem::path(a->out) / "rpcs.json").string()};
    for (const auto& f : found) {
      const std::string id = f.id.empty() ? f.image.stem().string() : f.id;
      for (const auto& other : images)
        if (other.id == id) fail_input(f.image.string(), ": two images have the id '", id, "' (", other.image.string(), ")");
      images.push_back({id, f.image, geometry::read_rpc(f.image)});
      in_names.push_back(f.image.string());
      out_names.push_back((std::filesystem::path(a->out) / (id + ".RPB")).string());
    }
    check_outputs(in_names, out_names);
    a->options.gauge = geometry::parse_bias_gauge(a->gauge);
    if (!a->reference.empty()) {
      const auto it = std::find_if(images.begin(), images.end(), [&](const auto& i) { return i.id == a->reference; });
      if (it == images.end()) fail_input("adjust: --reference '", a->reference, "' is not one of the images' ids");
      a->options.reference = static_cast<int>(it - images.begin());
    }
    const StreamOptions so = a->engine.stream(true);
    a->options.threads = so.threads;
    a->options.memory_budget = so.memory_budget;
    const stereo::BundleAdjustResult r = stereo::bundle_adjust(images, a->options);
    std::filesystem::create_directories(a->out);
    OutputFolder folder(a->out, in_names);
    stereo::write_adjustment(a->out, images, a->options, r);
    folder.commit();
    std::cerr << r.brief() << "\n";
    nlohmann::json summary = r.to_json();
    add_process_figures(summary, a->engine, watch);
    std::cout << summary.dump() << "\n";
  });
}

}  // namespace tessera::app
