#include "aoi_arguments.hpp"

#include <cmath>
#include <filesystem>

#include "tessera/core/error.hpp"
#include "tessera/stereo/rectify.hpp"

namespace tessera::app {

std::vector<stereo::AoiImage> aoi_images(const std::vector<std::string>& arguments) {
  std::vector<stereo::AoiImage> images;
  for (const std::string& input : arguments) {
    if (std::filesystem::is_directory(input)) {
      for (auto& image : stereo::images_in_folder(input)) images.push_back(std::move(image));
    } else {
      if (!std::filesystem::exists(input)) fail_input(input, ": no such image");
      images.push_back({{}, input, {}});
    }
  }
  return images;
}

void add_height_options(CLI::App& cmd, std::vector<double>& range, std::string& dem) {
  auto* r = cmd.add_option("--height-range", range, "MIN MAX heights of the scene (m, ellipsoid)")->expected(2);
  auto* d = cmd.add_option("--dem", dem, "DEM giving the height range instead")->check(CLI::ExistingFile);
  r->excludes(d);
}

std::pair<double, double> scene_heights(const std::string& command, const std::vector<double>& range,
                                        const std::string& dem) {
  if (!dem.empty()) return stereo::dem_height_range(dem);
  if (range.size() == 2) {
    if (!std::isfinite(range[0]) || !std::isfinite(range[1]) || !(range[0] < range[1]))
      fail_input(command, ": --height-range ", range[0], " ", range[1], ": MIN and MAX must be finite numbers with MIN < MAX");
    return {range[0], range[1]};
  }
  fail_input(command, ": give the scene's heights with --height-range MIN MAX or --dem DEM.tif");
}

}  // namespace tessera::app
