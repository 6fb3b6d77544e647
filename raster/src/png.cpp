#include "tessera/raster/png.hpp"

#include <opencv2/imgcodecs.hpp>

#include <vector>

#include "tessera/core/atomic_file.hpp"
#include "tessera/core/error.hpp"

namespace tessera::raster {
namespace {

template <class T>
void write_grey_png(View<const T> image, const std::filesystem::path& path, int type) {
  if (image.rect().empty()) fail_input("cannot write an empty image to PNG '", path.string(), "'");
  cv::Mat m(static_cast<int>(image.height()), static_cast<int>(image.width()), type);
  for (i64 y = 0; y < image.height(); ++y) {
    T* row = m.ptr<T>(static_cast<int>(y));
    for (i64 x = 0; x < image.width(); ++x) row[x] = image(image.x0() + x, image.y0() + y);
  }
  std::vector<std::uint8_t> png;
  if (!cv::imencode(".png", m, png)) fail_input("cannot encode PNG for '", path.string(), "'");
  write_file_atomically(path, std::string_view(reinterpret_cast<const char*>(png.data()), png.size()));
}

}  // namespace

void write_png(View<const std::uint8_t> image, const std::filesystem::path& path) { write_grey_png(image, path, CV_8UC1); }
void write_png(View<const std::uint16_t> image, const std::filesystem::path& path) { write_grey_png(image, path, CV_16UC1); }

}  // namespace tessera::raster
