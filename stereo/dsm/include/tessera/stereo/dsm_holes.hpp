// Filling the small holes of a DSM (pairwise or fused), streamed.
//
// A hole is a 4-connected component of NaN cells. Every hole of fewer than
// max_cells cells that does not touch the raster's edge is filled: each of
// its cells gets the inverse-distance-weighted mean (weights 1 / d^2) of the
// valid cells 4-adjacent to the hole. Larger holes (water, occlusions behind
// buildings) stay NaN.
//
// Streaming: a tile reads its core grown by max_cells + 1 cells, which holds
// the whole of any hole small enough to fill that touches the core, and its
// border; so the result is the same for every tile size and thread count.
// Failure modes: max_cells < 1 or above 100000 is an InputError; the input
// must be one float32 band the size of the output.
#pragma once

#include "tessera/core/raster_source.hpp"
#include "tessera/core/stream.hpp"

namespace tessera::stereo {

struct HoleFillSummary {
  i64 holes = 0, cells = 0;  // filled
  StreamSummary stream;
};

HoleFillSummary fill_small_holes(const RasterSource& heights, RasterSink& out, i64 max_cells,
                                 const StreamOptions& stream_options);

}  // namespace tessera::stereo
