#include "aoi_arguments.hpp"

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

std::pair<double, double> scene_heights(const std::string& command, const std::vector<double>& range,
                                        const std::string& dem) {
  if (!dem.empty()) return stereo::dem_height_range(dem);
  if (range.size() == 2) return {range[0], range[1]};
  fail_input(command, ": give the scene's heights with --height-range MIN MAX or --dem DEM.tif");
}

}  // namespace tessera::app
