// The scene of `tessera bench remap`, shared by the executable's
// implementation (bench_raster.cpp) and the cv::remap one in
// libtessera-opencv.so (bench_remap_opencv.cpp), so both resample the same
// pixels: a float32 texture and a rotation (20 degrees) + shear (0.15) map
// about the image centre (output (x, y) -> source position).
#pragma once

#include <cmath>

#include "tessera/core/rect.hpp"

namespace tessera::app::bench_remap {

inline float texture_value(i64 x, i64 y) {
  return static_cast<float>(((x * 7 + y * 13) & 255) + 40.0 * std::sin(0.01 * static_cast<double>(x)) *
                                                            std::cos(0.013 * static_cast<double>(y)));
}

struct RotationShear {
  double c, s, shear, centre;
  explicit RotationShear(i64 size)
      : c(std::cos(20.0 * M_PI / 180)), s(std::sin(20.0 * M_PI / 180)), shear(0.15), centre(0.5 * double(size - 1)) {}
  void operator()(i64 x, i64 y, float& mx, float& my) const {
    const double dx = double(x) - centre, dy = double(y) - centre;
    const double u = dx + shear * dy;
    mx = static_cast<float>(c * u - s * dy + centre);
    my = static_cast<float>(s * u + c * dy + centre);
  }
};

}  // namespace tessera::app::bench_remap
