// Quicklooks: small 8-bit PNG previews of any raster, streamed.
//
// The raster is read in strips and box-averaged by an integer factor
// f = ceil(max(width, height) / max_size) (f = 1 for small rasters), so that
// only one strip of f rows and the overview (at most max_size x max_size)
// are in memory, whatever the raster's size. Invalid pixels (NaN, or an
// integer raster's nodata) are left out of the averages; an overview pixel
// with no valid pixel is invalid.
//
// The stretch maps [low, high] linearly onto the output levels: low and high
// are the given percentiles of the valid overview values (of every pixel when
// f = 1), or a fixed range when given.
//   * Gray: 8-bit grey PNG; valid pixels take 1..255, invalid pixels 0.
//   * Colour maps (viridis, turbo, jet, magma, inferno, plasma; OpenCV's
//     tables): 8-bit RGB PNG; invalid pixels take nan_color (magenta by
//     default, which none of these maps contains).
// Legend: a JSON sidecar "<out>.json" records the source, band, colormap,
// low/high values and percentiles, the downsampling factor, the NaN colour
// and the pixel counts, so a disparity or DSM quicklook can be read
// quantitatively.
//
// Conventions: pixel (x, y) = column x, row y, top-left pixel centre (0, 0);
// overview pixel (i, j) covers source pixels [i f, (i + 1) f) x [j f, (j + 1) f).
// Errors: InputError for invalid options (band, percentiles, range, size),
// an unknown colormap name, or a PNG that cannot be written. Outputs are
// written under a temporary name and renamed.
// Tested by tests/raster/quicklook_test.cpp.
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>

#include "tessera/core/image.hpp"
#include "tessera/core/raster_source.hpp"

namespace tessera::raster {

enum class Colormap { Gray, Viridis, Turbo, Jet, Magma, Inferno, Plasma };
// "gray" (or "grey"), "viridis", "turbo", "jet", "magma", "inferno", "plasma".
Colormap parse_colormap(const std::string& name);
const char* colormap_name(Colormap c);

struct QuicklookOptions {
  int band = 0;
  double low_percentile = 2.0;    // 0 <= low < high <= 100
  double high_percentile = 98.0;
  // A fixed stretch range instead of the percentiles (both or neither).
  std::optional<double> low_value, high_value;
  Colormap colormap = Colormap::Gray;
  std::array<std::uint8_t, 3> nan_color{255, 0, 255};  // RGB, colour maps only
  i64 max_size = 2048;            // longer side of the overview; 16 .. 65536
  bool write_legend = true;       // the "<out>.json" sidecar
  std::string source_name;        // the legend's "source" (empty: the raster's describe())
  // Throws InputError naming the option, its value and what is allowed
  // ("quicklook option max_size = 8: must be in 16 .. 65536").
  void validate() const;
};

struct QuicklookSummary {
  i64 factor = 1;                 // downsampling factor
  i64 width = 0, height = 0;      // of the PNG
  double low = 0, high = 0;       // the stretch range used
  i64 valid_pixels = 0, invalid_pixels = 0;  // of the overview
  std::filesystem::path png, legend;
  std::string brief() const;
};

// The streamed overview of one band as float (NaN = invalid) and its factor.
Image<float> overview(const RasterSource& src, int band, i64 max_size, i64* factor = nullptr);

QuicklookSummary write_quicklook(const RasterSource& src, const std::filesystem::path& png_path,
                                 const QuicklookOptions& options = {});

}  // namespace tessera::raster
