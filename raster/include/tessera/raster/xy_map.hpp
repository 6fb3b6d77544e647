// x/y maps: stitching per-tile homographies into one chip-level map (with
// overlap averaging, the method of Patil et al. 2019 section 3 / de Franchis
// et al. 2014), and inverting a forward map.
//
// Conventions (DESIGN.md section 3): pixel centres at integer coordinates,
// top-left pixel centre (0, 0), x = column, y = row. A forward map (2 bands,
// float32: band 0 = x, band 1 = y) gives for every pixel p of the rectified
// chip the position F(p) in the unrectified chip it comes from; an inverse
// map, on the unrectified grid, gives for every pixel q the rectified
// position G(q) with F(G(q)) = q. NaN = no value.
//
// Map averaging: each tile contributes its homography H (rectified (x, y, 1)
// -> unrectified, in the common rectified frame of the chip: apply any
// per-tile translation before handing H over) over its footprint (the
// rectified pixels the tile covers). Where footprints overlap, x and y are
// the weighted mean of the tiles' values, so seams are smooth; pixels no
// tile covers are NaN. Weights: Uniform (1 everywhere: the paper's plain
// average) or Feather (the product of the distances + 0.5 to the nearer
// left/right and top/bottom footprint borders, each optionally capped: a
// tile fades out towards its own border, so the stitched map is nearly
// continuous across footprint edges). A tile whose H sends a pixel
// to or behind the line at infinity (w <= 0) does not contribute there.
// Results do not depend on the tile grid or the thread count (pieces are
// summed in their list order, per pixel).
//
// Map inversion: the forward map is treated as bilinear between pixel
// centres. Each cell (4 neighbouring pixels, all finite) maps to a bilinear
// patch of the unrectified plane; every unrectified pixel centre inside a
// patch gets the patch's (Newton-solved) rectified position. Where patches
// overlap (a folded map) the first cell in row-major order wins, so results
// do not depend on the tiling. Streamed per inverse tile: a streamed
// reduction over the forward map computes the bounding box of its values per
// block of cells, and each inverse tile's plan step picks the blocks whose
// boxes meet it: the engine reads only those.
// forward(inverse(q)), with forward evaluated bilinearly, equals q to
// float32 storage precision (tested < 0.01 px; measured 2.6e-5 px on a bent
// rotation).
//
// Errors: InputError for invalid options, an output that is not 2 float32
// bands, a footprint that is empty, a non-finite homography.
// Tested by tests/raster/xy_map_test.cpp.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "tessera/core/image.hpp"
#include "tessera/core/raster_source.hpp"
#include "tessera/core/stream.hpp"

namespace tessera::raster {

// Row-major 3x3: (x', y', w') = H (x, y, 1), result (x'/w', y'/w').
using Homography = std::array<double, 9>;

struct TileMapPiece {
  Rect footprint;  // rectified pixels the tile covers (parts outside the map are ignored)
  Homography H;    // rectified (x, y) -> unrectified (x', y')
};

enum class MapWeight { Uniform, Feather };

struct MapAveragingOptions {
  MapWeight weight = MapWeight::Uniform;
  // Feather only: each of the two distances is capped at this many pixels
  // (a plateau inside the tile); 0 = no cap. >= 0.
  double feather_cap = 0;
  StreamOptions stream;
  void validate() const;  // throws InputError naming the option
};

struct MapAveragingSummary {
  StreamSummary stream;
  i64 pieces = 0;
  i64 covered_pixels = 0;    // pixels with a value
  i64 uncovered_pixels = 0;  // NaN: no tile covers them
  int max_overlap = 0;       // most pieces contributing to one pixel
  std::string brief() const;
};

// Writes the stitched forward map (2 bands f32) into map_out, whose extent
// is the common rectified frame. Does not commit chip files.
MapAveragingSummary average_tile_maps(const std::vector<TileMapPiece>& pieces, RasterSink& map_out,
                                      const MapAveragingOptions& options = {});

// The weight a piece gives pixel (x, y) of its footprint (exposed for tests).
double piece_weight(const Rect& footprint, i64 x, i64 y, const MapAveragingOptions& options);

struct MapInversionOptions {
  i64 block = 64;  // cells per side of a pre-pass block; 8 .. 4096
  int newton_iterations = 12;  // per patch test; 2 .. 50
  StreamOptions stream;
  void validate() const;  // throws InputError naming the option
};

struct MapInversionSummary {
  StreamSummary stream;
  i64 inverted_pixels = 0;   // inverse pixels with a value
  i64 uncovered_pixels = 0;  // NaN: no forward cell covers them
  i64 largest_window = 0;    // forward-map pixels read for one inverse tile
  double box_seconds = 0;    // the reduction of the forward map into block boxes
  double seconds = 0;        // the whole job
  std::string brief() const;
};

// forward_map: 2 bands (x, y) on the rectified grid. inverse_map: 2 bands
// f32 on the unrectified grid (its size is the unrectified chip's).
MapInversionSummary invert_map(const RasterSource& forward_map, RasterSink& inverse_map,
                               const MapInversionOptions& options = {});

// The pure kernel on one inverse tile: fills gx/gy (same rect) from the
// forward-map cells inside fx/fy's rect (same rect), first cell in row-major
// order winning; pixels no cell covers are NaN.
void invert_map_tile(View<const float> fx, View<const float> fy, View<float> gx, View<float> gy,
                     int newton_iterations = 12);

// Bilinear evaluation of a 2-band map at (x, y) (for tests and checks): NaN
// when a touched pixel is NaN or outside.
std::array<double, 2> sample_map_bilinear(View<const float> mx, View<const float> my, double x, double y);

}  // namespace tessera::raster
