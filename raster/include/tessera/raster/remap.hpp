// Remap: resamples a source raster through an x/y map.
//
//   out(x, y) = source sampled at (map_x(x, y), map_y(x, y))
//
// Conventions (DESIGN.md section 3): pixel centres at integer coordinates,
// the top-left pixel's centre is (0, 0) (as cv::remap); the map is a 2-band
// float32 raster (band 0 = x, band 1 = y) of the output's size giving, for
// each output pixel, the source position it comes from; NaN = invalid.
//
// Interpolation uses exact float32 weights (no quantisation: cv::remap rounds
// its weights to 1/32 px, which sub-pixel rectification cannot afford); the
// arithmetic is the same on the AVX2 and the portable path (no FMA), so the
// results do not depend on the CPU either:
//   * bilinear: taps floor(x) .. floor(x) + 1;
//   * bicubic: Keys' cubic convolution with parameter a (default -0.5, the
//     third-order accurate choice; OpenCV uses -0.75), taps floor(x) - 1 ..
//     floor(x) + 2.
// Nodata: a tap "touches" the sample when its weight is non-zero (so an
// integer map coordinate uses only that row/column, and an identity map
// reproduces every pixel, borders included). An output pixel is NaN when its
// map value is NaN or when a touched tap lies outside the source raster, is
// NaN, or equals the source's nodata value (integer sources).
//
// Streaming: the output is cut into tiles; the source window each tile needs
// is derived from that tile's map values (min/max of the finite values, grown
// by the interpolation footprint, clipped to the source) by the kernel's plan
// step, which the engine runs over its own grid inside the budget (it reads
// the tile's map), and the engine then reads that window of the source. So
// maps that rotate, shear or bend, and windows far from the tile's own
// position, work; memory follows the budget, and when the largest window
// does not fit the engine shrinks the tiles (each output pixel is computed
// from its own map value and source pixels only, so results are
// bit-identical for every tile size and thread count).
//
// Errors: InputError for invalid options, a map that is not 2 bands or whose
// size differs from the output's, an output whose bands differ from the
// source's, or an output that is not float32.
// Tested by tests/raster/remap_test.cpp (naive per-pixel reference, tile and
// thread invariance, nodata, rotated/sheared/bent maps, errors).
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "tessera/core/image.hpp"
#include "tessera/core/raster_source.hpp"
#include "tessera/core/stream.hpp"

namespace tessera::raster {

enum class Interpolation { Bilinear, Bicubic };
// "bilinear" or "bicubic"; InputError otherwise.
Interpolation parse_interpolation(const std::string& name);
const char* interpolation_name(Interpolation interp);

struct RemapOptions {
  Interpolation interpolation = Interpolation::Bilinear;
  // Keys' cubic parameter, in [-1, 0). Bicubic only.
  float cubic_a = -0.5f;
  // Tile size, threads, memory budget of the streamed job.
  StreamOptions stream;

  // Throws InputError naming the option and what is allowed.
  void validate() const;
};

struct RemapSummary {
  StreamSummary stream;        // stream.plan_seconds: deriving the source windows from the map
  i64 output_pixels = 0;       // per band
  i64 largest_window = 0;      // pixels of the largest source window of a tile
  i64 empty_tiles = 0;         // tiles whose map reaches no source pixel
  std::string brief() const;
};

// Per-row buffers of the vectorized bilinear path, reused across tiles (one
// per worker in a streamed job).
struct RemapScratch {
  std::vector<std::int32_t> offset;
  std::vector<float> fx, fy;
  std::vector<std::uint8_t> fast;
  void resize(std::size_t n);
};

// The part of the source a tile's map needs: the bounding box of every tap
// of every finite map value, clipped to source_extent (empty when no tap lies
// on the source).
Rect remap_source_window(View<const float> map_x, View<const float> map_y, const Rect& source_extent,
                         Interpolation interpolation);

// The pure kernel on one tile: out.rect() must equal map_x.rect() and
// map_y.rect(); src covers the part of the source raster available (taps
// outside src.rect() count as outside the source, so src must hold at least
// remap_source_window(...) of the tile). nodata: the source's integer nodata
// value as converted to float, or nullopt. scratch: reused buffers (none:
// the call makes its own).
void remap_tile(View<const float> src, std::optional<float> nodata, View<const float> map_x,
                View<const float> map_y, View<float> out, Interpolation interpolation, float cubic_a = -0.5f,
                RemapScratch* scratch = nullptr);

// The streamed job: every band of src through map (2 bands: x, y) into out
// (float32, src's bands, map's size). Pixels of any source type are
// converted to float32. Does not commit output chip files (the caller does,
// after success).
RemapSummary remap(const RasterSource& src, const RasterSource& map, RasterSink& out,
                   const RemapOptions& options = {});

}  // namespace tessera::raster
