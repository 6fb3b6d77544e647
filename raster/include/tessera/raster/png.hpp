// Full-resolution PNG files of one band, lossless: 8-bit (masks) and 16-bit
// (KITTI-style disparities) grey images, published atomically (temporary
// name, then rename). For scaled previews of any raster see quicklook.hpp.
// Failure modes: an empty image or a PNG that cannot be encoded or written
// is an InputError naming the file.
#pragma once

#include <cstdint>
#include <filesystem>

#include "tessera/core/image.hpp"

namespace tessera::raster {

void write_png(View<const std::uint8_t> image, const std::filesystem::path& path);
void write_png(View<const std::uint16_t> image, const std::filesystem::path& path);

}  // namespace tessera::raster
