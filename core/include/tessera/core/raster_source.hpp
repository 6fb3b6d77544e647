// RasterSource and RasterSink: what the streaming engine reads tiles from and
// writes tiles to, whatever stores the pixels (a memory-mapped chip file, an
// in-memory image, a GDAL dataset in tessera::raster, ...).
//
// Contract:
//  * info() is constant for the object's lifetime; the extent is
//    {0, 0, width, height}.
//  * read(band, window, dst): window lies inside the extent, dst.rect ==
//    window, dst.type == info().type. Concurrent reads are allowed unless
//    concurrent_reads() is false (the engine then serializes them).
//  * write(band, src): src.rect lies inside the extent and src.type ==
//    info().type. Concurrent writes of disjoint rectangles are allowed unless
//    concurrent_writes() is false.
//  * Sinks that the engine accumulates into (OutputPort::accumulate) must
//    also be readable: readable() returns true and read() works.
// Errors (I/O failures) are thrown as tessera::Error naming the file.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "tessera/core/image.hpp"

namespace tessera {

struct RasterInfo {
  i64 width = 0;
  i64 height = 0;
  int bands = 1;
  PixelType type = PixelType::F32;
  std::optional<double> nodata;  // integer rasters; float rasters use NaN

  Rect extent() const { return Rect{0, 0, width, height}; }
};

class RasterSource {
 public:
  virtual ~RasterSource() = default;
  virtual RasterInfo info() const = 0;
  virtual void read(int band, const Rect& window, const AnyView& dst) const = 0;
  virtual bool concurrent_reads() const { return true; }
  // Memory a read of this window holds while it runs (e.g. the mapped pages
  // of a chip file), per band; the engine counts it against the budget.
  virtual i64 access_bytes(const Rect& window) const { return 0; }
  // A name for error messages (a file path, "memory", ...).
  virtual std::string describe() const = 0;
};

class RasterSink {
 public:
  virtual ~RasterSink() = default;
  virtual RasterInfo info() const = 0;
  virtual void write(int band, const AnyView& src) = 0;
  virtual bool concurrent_writes() const { return true; }
  virtual bool readable() const { return false; }
  virtual void read(int band, const Rect& window, const AnyView& dst) const;  // default: InternalError
  // As RasterSource::access_bytes, for a write of this window.
  virtual i64 access_bytes(const Rect& window) const { return 0; }
  virtual std::string describe() const = 0;
};

// In-memory bands (all of one type and size) as a source and a sink.
template <class T>
class ImageRaster final : public RasterSource, public RasterSink {
 public:
  explicit ImageRaster(std::vector<Image<T>> bands, std::optional<double> nodata = std::nullopt);
  ImageRaster(i64 width, i64 height, int bands, T fill = T{});

  RasterInfo info() const override;
  void read(int band, const Rect& window, const AnyView& dst) const override;
  void write(int band, const AnyView& src) override;
  bool readable() const override { return true; }
  std::string describe() const override { return "in-memory raster"; }

  Image<T>& band(int b) { return bands_.at(static_cast<std::size_t>(b)); }
  const Image<T>& band(int b) const { return bands_.at(static_cast<std::size_t>(b)); }

 private:
  View<const T> band_view(int band) const;
  std::vector<Image<T>> bands_;
  std::optional<double> nodata_;
};

// Copies src into dst converting the pixel type (saturating to the target
// range for integer targets, NaN -> 0 for integer targets). Same rect sizes.
void convert_pixels(const AnyView& src, const AnyView& dst);

}  // namespace tessera
