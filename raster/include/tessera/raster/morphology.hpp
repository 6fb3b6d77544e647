// Grey-scale morphology on float rasters: the minimum (erosion) and maximum
// (dilation) over a square window, and the opening built from them (the
// ground model of a DSM: stereo/dsm's building_mask.hpp).
//
//   min_filter(in, out, r): out(x, y) = min of in over [x - r, x + r] x
//                           [y - r, y + r], clipped to in's rect;
//   max_filter: the same with the maximum.
//
// Conventions: views carry their absolute rects (core/image.hpp); out's rect
// must lie inside in's (a tile's core inside its window grown by the radius,
// or the same rect). NaN cells are left out of the window; a window without a
// valid cell gives NaN.
// Method: van Herk / Gil-Werman, separable (rows, then columns): about three
// comparisons per cell and pass whatever the radius, so a 100-cell radius
// (a 60 m building footprint at 0.3 m) costs what a 1-cell one does.
// Memory: one float buffer of out's width times in's rows, plus two lines.
// Failure modes: InputError for a negative radius or an out rect that is not
// inside in's.
// Tested by tests/raster/morphology_test.cpp (against the brute-force window).
#pragma once

#include "tessera/core/image.hpp"

namespace tessera::raster {

void min_filter(View<const float> in, View<float> out, i64 radius);
void max_filter(View<const float> in, View<float> out, i64 radius);

}  // namespace tessera::raster
