// Reductions of a raster band: the range of its values, histograms and exact
// percentiles, streamed through the engine in bounded memory.
//
// Valid values are finite (NaN and +-inf are not) and differ from the
// raster's nodata value (RasterInfo::nodata). Every raster_* function is one
// stream() (percentiles: two to four) over the band's tiles, whose per-tile
// summaries the engine combines in tile-id order; memory is that of the
// StreamOptions' budget, whatever the raster's size. value_range() is the
// same scan on a view in memory (tiles, SGM views, DEM windows).
//
// Percentiles are exact: the value of rank k = floor(q (n - 1) + 0.5) among
// the n valid values in ascending order (0 <= q <= 1), found by radix
// selection on the values' order-preserving bit patterns, 16 bits per pass
// (two passes for 8-, 16-bit and float rasters, four for 32-bit integers and
// doubles). An empty band has no percentile (NaN).
//
// Failure modes: an empty raster or a band it does not have, invalid
// histogram bounds or percentiles throw InputError naming the raster and
// what is allowed.
// Tested by tests/core/reduce_test.cpp against plain loops on rasters with
// NaN, +-inf and nodata.
#pragma once

#include <cstdint>
#include <limits>
#include <optional>
#include <vector>

#include "tessera/core/image.hpp"
#include "tessera/core/raster_source.hpp"
#include "tessera/core/stream.hpp"

namespace tessera {

struct ValueRange {
  i64 count = 0;    // valid values
  i64 invalid = 0;  // NaN, inf or nodata
  double min = std::numeric_limits<double>::infinity();
  double max = -std::numeric_limits<double>::infinity();
  double sum = 0;   // of the valid values (tiles add in tile order)

  bool empty() const { return count == 0; }
  double mean() const { return count ? sum / double(count) : std::numeric_limits<double>::quiet_NaN(); }
  void operator+=(const ValueRange& o);
};

// The valid values' range of a view (nodata: an integer raster's nodata value).
template <class T>
ValueRange value_range(View<const T> view, std::optional<double> nodata = std::nullopt);

ValueRange raster_range(const RasterSource& source, int band = 0, const StreamOptions& options = {});

struct Histogram {
  double lo = 0, hi = 1;   // equal bins over [lo, hi]; a value equal to hi counts in the last bin
  std::vector<i64> bins;
  i64 below = 0, above = 0;  // valid values outside [lo, hi]
  i64 invalid = 0;
  i64 in_bins() const;
  void operator+=(const Histogram& o);
};

// bins >= 1, lo < hi (finite).
Histogram raster_histogram(const RasterSource& source, int band, double lo, double hi, int bins,
                           const StreamOptions& options = {});

// One value per q (each in [0, 1]), NaN for an empty band.
std::vector<double> raster_percentiles(const RasterSource& source, int band, const std::vector<double>& q,
                                       const StreamOptions& options = {});

}  // namespace tessera
