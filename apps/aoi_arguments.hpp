// What the AOI commands (pairs, adjust) take from their command line alike:
// the images (files with RPCs, or folders of them) and the scene's heights
// (--height-range MIN MAX or --dem). In libtessera-gdal.so.
#pragma once

#include <CLI/CLI.hpp>

#include <string>
#include <utility>
#include <vector>

#include "tessera/stereo/pair_selection.hpp"

namespace tessera::app {

// Each argument an image or a folder (stereo::images_in_folder); InputError
// naming an argument that does not exist.
std::vector<stereo::AoiImage> aoi_images(const std::vector<std::string>& arguments);

// --height-range MIN MAX and --dem DEM (one or the other) on `cmd`.
void add_height_options(CLI::App& cmd, std::vector<double>& range, std::string& dem);

// (min, max) from the DEM when one is named, else from `range` (two values);
// InputError "COMMAND: give the scene's heights ..." when neither is given,
// naming --height-range when its values are not finite with MIN < MAX.
std::pair<double, double> scene_heights(const std::string& command, const std::vector<double>& range,
                                        const std::string& dem);

}  // namespace tessera::app
