// Box downsampling of a raster band by an integer factor, streamed through
// the engine (the coarse level of a coarse-to-fine job: stereo/match's
// coarse disparity ranges).
//
//   out(i, j) = mean of the valid pixels of in over [i f, (i + 1) f) x
//               [j f, (j + 1) f) (clipped to the raster), NaN when none is;
//   out is ceil(width / f) x ceil(height / f) (downsampled_size()).
//
// Valid pixels are finite and differ from the source's nodata value
// (RasterInfo::nodata, integer rasters); the output is float32. The centre
// of coarse pixel i sits at fine coordinate i f + (f - 1) / 2, so a shift of
// d coarse pixels is one of f d fine pixels (a disparity scales by f).
// The same averages as the quicklook's overview (quicklook.hpp), as a
// kernel: each tile of the coarse grid reads its f-times-larger window of
// the source, so memory follows the budget, not the raster's size.
// Failure modes: InputError for a factor outside 1..64, a band the source
// does not have, or a sink that is not f32 of downsampled_size().
// Tested by tests/raster/downsample_test.cpp (against a plain loop, tile
// invariance, NaN and nodata).
#pragma once

#include <optional>

#include "tessera/core/kernel.hpp"
#include "tessera/core/raster_source.hpp"
#include "tessera/core/stream.hpp"

namespace tessera::raster {

// ceil(size / factor) in both directions.
Rect downsampled_size(i64 width, i64 height, i64 factor);

// The kernel box_downsample() streams over the coarse grid: input 0 = the
// source band (f32, read over the tile's core times factor, NaN outside),
// output 0 = the coarse band. `nodata`: a value of the source to leave out.
Kernel<> box_downsample_kernel(i64 factor, std::optional<double> nodata = std::nullopt);

// Writes the box means of `band` of src into dst (f32, downsampled_size()),
// tile by tile of options' tile size over dst.
StreamSummary box_downsample(const RasterSource& src, int band, RasterSink& dst, i64 factor,
                             const StreamOptions& options = {});

}  // namespace tessera::raster
