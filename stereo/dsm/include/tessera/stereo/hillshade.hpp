// Hillshade of a DSM, for quicklooks of the relief (DESIGN.md's DSM outputs):
// Lambertian shading of the surface under a sun at azimuth 315 degrees
// (north-west) and elevation 45 degrees, the usual cartographic convention,
// from the DSM's central-difference slopes. Values in [0, 1]; NaN where the
// cell or one of its four neighbours has no height.
//
// Streaming: a tile kernel with a halo of one cell: the same for every tile
// size. write_hillshade_png() writes it as an 8-bit PNG quicklook
// (raster::write_quicklook, fixed range [0, 1], NaN as black).
#pragma once

#include <filesystem>

#include "tessera/core/raster_source.hpp"
#include "tessera/core/stream.hpp"

namespace tessera::stereo {

// Streams the hillshade of `heights` (cells dx x |dy| metres) into `out`
// (float32, the same size).
StreamSummary hillshade(const RasterSource& heights, double dx, double dy, RasterSink& out,
                        const StreamOptions& stream_options);

// hillshade() into a scratch chip beside png, then the PNG (and its legend).
void write_hillshade_png(const RasterSource& heights, double dx, double dy, const std::filesystem::path& png,
                         const StreamOptions& stream_options);

}  // namespace tessera::stereo
