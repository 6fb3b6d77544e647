#include "tessera/core/raster_source.hpp"

#include <cmath>
#include <limits>

namespace tessera {

void RasterSink::read(int, const Rect&, const AnyView&) const {
  TESSERA_ASSERT(false, "sink '", describe(), "' is not readable");
}

template <class T>
ImageRaster<T>::ImageRaster(std::vector<Image<T>> bands, std::optional<double> nodata)
    : bands_(std::move(bands)), nodata_(nodata) {
  if (bands_.empty()) fail_input("in-memory raster needs at least one band");
  for (const auto& b : bands_)
    if (b.rect() != Rect{0, 0, bands_.front().width(), bands_.front().height()})
      fail_input("in-memory raster: every band must cover {0, 0, w, h} of the first band, got ", b.rect());
}

template <class T>
ImageRaster<T>::ImageRaster(i64 width, i64 height, int bands, T fill) {
  if (bands < 1) fail_input("in-memory raster needs at least one band, got ", bands);
  for (int b = 0; b < bands; ++b) bands_.emplace_back(width, height, fill);
}

template <class T>
RasterInfo ImageRaster<T>::info() const {
  return RasterInfo{bands_.front().width(), bands_.front().height(), static_cast<int>(bands_.size()),
                    pixel_type_of<T>, nodata_};
}

template <class T>
void ImageRaster<T>::read(int band, const Rect& window, const AnyView& dst) const {
  TESSERA_ASSERT(band >= 0 && band < static_cast<int>(bands_.size()), "band ", band);
  TESSERA_ASSERT(dst.rect == window, "read window ", window, " into view ", dst.rect);
  copy_pixels(band_view(band), dst.as<T>());
}

template <class T>
void ImageRaster<T>::write(int band, const AnyView& src) {
  TESSERA_ASSERT(band >= 0 && band < static_cast<int>(bands_.size()), "band ", band);
  copy_pixels(View<const T>(src.as<T>()), bands_[static_cast<std::size_t>(band)].view().sub(src.rect));
}

template <class T>
View<const T> ImageRaster<T>::band_view(int band) const {
  return bands_[static_cast<std::size_t>(band)].view();
}

template class ImageRaster<std::uint8_t>;
template class ImageRaster<std::uint16_t>;
template class ImageRaster<std::int16_t>;
template class ImageRaster<std::uint32_t>;
template class ImageRaster<std::int32_t>;
template class ImageRaster<float>;
template class ImageRaster<double>;

namespace {

template <class To, class From>
To convert_value(From v) {
  if constexpr (std::is_floating_point_v<To>) {
    return static_cast<To>(v);
  } else {
    if constexpr (std::is_floating_point_v<From>) {
      if (std::isnan(v)) return To{0};
      const double r = std::nearbyint(static_cast<double>(v));
      if (r <= static_cast<double>(std::numeric_limits<To>::min())) return std::numeric_limits<To>::min();
      if (r >= static_cast<double>(std::numeric_limits<To>::max())) return std::numeric_limits<To>::max();
      return static_cast<To>(r);
    } else {
      const long long x = static_cast<long long>(v);
      if (x < static_cast<long long>(std::numeric_limits<To>::min())) return std::numeric_limits<To>::min();
      if (x > static_cast<long long>(std::numeric_limits<To>::max())) return std::numeric_limits<To>::max();
      return static_cast<To>(x);
    }
  }
}

}  // namespace

void convert_pixels(const AnyView& src, const AnyView& dst) {
  TESSERA_ASSERT(src.rect.width == dst.rect.width && src.rect.height == dst.rect.height, "convert ", src.rect,
                 " into ", dst.rect);
  visit_pixel_type(src.type, [&](auto s) {
    using From = decltype(s);
    visit_pixel_type(dst.type, [&](auto d) {
      using To = decltype(d);
      const auto* in = static_cast<const From*>(src.data);
      auto* out = static_cast<To*>(dst.data);
      for (i64 y = 0; y < src.rect.height; ++y) {
        const From* a = in + y * src.stride;
        To* b = out + y * dst.stride;
        if constexpr (std::is_same_v<From, To>) {
          std::copy(a, a + src.rect.width, b);
        } else {
          for (i64 x = 0; x < src.rect.width; ++x) b[x] = convert_value<To>(a[x]);
        }
      }
    });
  });
}

}  // namespace tessera
