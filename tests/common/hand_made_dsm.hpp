// A DSM tile of hand-made heights for the ray and shadow march tests.
#pragma once

#include "tessera/core/image.hpp"

namespace tessera::testing {

// A DSM over `rect` (global cells) with the heights f(x, y).
template <class F>
Image<float> hand_made_dsm(const Rect& rect, F f) {
  Image<float> dsm(rect);
  for (i64 y = rect.y; y < rect.bottom(); ++y)
    for (i64 x = rect.x; x < rect.right(); ++x) dsm(x, y) = static_cast<float>(f(x, y));
  return dsm;
}

}  // namespace tessera::testing
