// tessera pairs IMAGES... --out pairs.json: the stereo pairs of an AOI worth
// rectifying (thin front end over tessera::stereo::select_image_pairs,
// pair_selection.hpp): each argument an image with an RPC or a folder of
// them; writes pairs.json (options, images, selected pairs sorted by time
// difference, rejected pairs with reasons) and prints one line per pair.
#include <filesystem>
#include <iomanip>
#include <iostream>

#include "aoi_arguments.hpp"
#include "commands.hpp"
#include "tessera/core/atomic_file.hpp"
#include "tessera/stereo/pair_selection.hpp"

namespace tessera::app {

void register_pairs_commands(CLI::App& app) {
  auto* cmd = app.add_subcommand("pairs", "Select the stereo pairs of an AOI (viewing angles, time difference)");
  struct Args {
    std::vector<std::string> inputs;
    std::string out, dem;
    std::vector<double> height_range, centre, intersection;
    stereo::PairSelectionOptions options;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("IMAGES", a->inputs, "Images with RPCs, or folders of them (.tif, .ntf)")->required();
  cmd->add_option("--out", a->out, "Output pairs.json")->required()->check(non_empty_path());
  add_height_options(*cmd, a->height_range, a->dem);
  cmd->add_option("--centre", a->centre, "LON LAT of the AOI centre (default: the first image's RPC centre)")
      ->expected(2);
  cmd->add_option("--off-nadir-max", a->options.off_nadir_max_deg, "Images further from nadir are dropped (deg)")
      ->capture_default_str();
  cmd->add_option("--intersection", a->intersection, "MIN MAX intersection angle of a pair (deg; default 5 45)")
      ->expected(2);
  cmd->add_option("--max-days", a->options.max_time_difference_days, "Largest time difference of a pair (days)");
  cmd->add_option("--per-image", a->options.max_pairs_per_image, "Pairs an image may join, closest in time first (0: any)")
      ->capture_default_str();
  cmd->callback([a] {
    const std::vector<stereo::AoiImage> images = aoi_images(a->inputs);
    const auto [h_min, h_max] = scene_heights("pairs", a->height_range, a->dem);
    {
      std::vector<std::string> in_names{a->dem};
      for (const auto& image : images) in_names.push_back(image.image.string());
      check_outputs(in_names, {a->out});
    }
    if (a->intersection.size() == 2)
      a->options.intersection_min_deg = a->intersection[0], a->options.intersection_max_deg = a->intersection[1];
    std::optional<stereo::GroundPoint> centre;
    if (a->centre.size() == 2) centre = stereo::GroundPoint{a->centre[0], a->centre[1], 0.5 * (h_min + h_max)};
    const stereo::PairSelection s = stereo::select_image_pairs(images, centre, h_min, h_max, a->options);
    write_file_atomically(a->out, s.to_json(a->options).dump(2) + "\n");
    std::cout << s.selected.size() << " pairs of " << s.images.size() << " images (" << s.dropped_images.size()
              << " dropped, " << s.rejected.size() << " pairs rejected) -> " << a->out << "\n";
    for (const stereo::CandidatePair& c : s.selected) {
      std::cout << "  " << c.id(s.images) << std::fixed << std::setprecision(1)
                << "  intersection " << c.intersection_angle_deg << " deg";
      if (c.time_difference_days) std::cout << "  " << *c.time_difference_days << " days";
      std::cout << "  span ~" << c.expected_disparity_span_px << " px\n";
    }
  });
}

}  // namespace tessera::app
