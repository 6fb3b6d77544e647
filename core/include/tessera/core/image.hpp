// Views and owning images of one band of pixels.
//
//  * View<T> is a non-owning window onto pixels: a data pointer, the Rect it
//    covers in global (chip) coordinates, and a row stride in elements.
//    Kernels index it with global coordinates: view(x, y) is the pixel whose
//    centre is at (x, y) of the chip, wherever the tile sits. View<const T> is
//    the read-only view (a `const View<T>` still writes pixels, as in GIL);
//    View<T> converts to View<const T> implicitly.
//  * Image<T> owns its pixels (contiguous rows, stride == width) and hands out
//    views. It is movable, not copyable (copy explicitly with copy_pixels).
//  * AnyView is a View with its pixel type erased, used where the engine
//    moves pixels of a type known only at run time; as<T>() gets the typed
//    view back and throws InternalError on a type mismatch.
//
// Out-of-rect access is a bug: at() checks it with TESSERA_ASSERT in every
// build; operator() and row() check it in debug builds only (hot loops), which
// is how the engine's footprint check catches a kernel reading outside its
// views.
#pragma once

#include <cstring>
#include <memory>
#include <type_traits>

#include "tessera/core/error.hpp"
#include "tessera/core/pixel_type.hpp"
#include "tessera/core/rect.hpp"

namespace tessera {

template <class T>
class View {
 public:
  using value_type = std::remove_const_t<T>;

  View() = default;
  View(T* data, Rect rect, i64 stride) : data_(data), rect_(rect), stride_(stride) {
    TESSERA_ASSERT(rect.empty() || stride >= rect.width, "stride ", stride, " < width ", rect.width);
  }
  // Read-only view of a writable one.
  template <class U, class = std::enable_if_t<std::is_same_v<const U, T> && !std::is_same_v<U, T>>>
  View(const View<U>& other) : data_(other.data()), rect_(other.rect()), stride_(other.stride()) {}

  T* data() const { return data_; }
  const Rect& rect() const { return rect_; }
  i64 x0() const { return rect_.x; }
  i64 y0() const { return rect_.y; }
  i64 width() const { return rect_.width; }
  i64 height() const { return rect_.height; }
  i64 stride() const { return stride_; }
  bool empty() const { return rect_.empty(); }

  // Pixel at global (x, y); checked in debug builds only.
  T& operator()(i64 x, i64 y) const {
    TESSERA_DEBUG_ASSERT(rect_.contains(x, y), "pixel (", x, ", ", y, ") outside view ", rect_);
    return data_[(y - rect_.y) * stride_ + (x - rect_.x)];
  }
  // Pixel at global (x, y); checked against rect().
  T& at(i64 x, i64 y) const {
    TESSERA_ASSERT(rect_.contains(x, y), "pixel (", x, ", ", y, ") outside view ", rect_);
    return (*this)(x, y);
  }
  // Pointer to the first pixel (x = rect().x) of global row y (a row of
  // the view; checked in debug builds only).
  T* row(i64 y) const {
    TESSERA_DEBUG_ASSERT(y >= rect_.y && y < rect_.bottom(), "row ", y, " outside view ", rect_);
    return data_ + (y - rect_.y) * stride_;
  }

  // The part of this view inside r (r must lie inside rect()).
  View sub(const Rect& r) const {
    TESSERA_ASSERT(rect_.contains(r), "sub-rect ", r, " outside view ", rect_);
    if (r.empty()) return View(data_, Rect{r.x, r.y, 0, 0}, stride_);
    return View(&(*this)(r.x, r.y), r, stride_);
  }

  // Sets every pixel to v.
  void fill(value_type v) const requires(!std::is_const_v<T>) {
    for (i64 y = rect_.y; y < rect_.bottom(); ++y) std::fill_n(row(y), rect_.width, v);
  }

 private:
  T* data_ = nullptr;
  Rect rect_{};
  i64 stride_ = 0;
};

template <class T>
class Image {
 public:
  Image() = default;
  explicit Image(Rect rect) : rect_(rect) {
    TESSERA_ASSERT(rect.width >= 0 && rect.height >= 0, "negative image size ", rect);
    if (!rect.empty()) data_.reset(new T[static_cast<std::size_t>(rect.area())]);
  }
  Image(Rect rect, T value) : Image(rect) { view().fill(value); }
  Image(i64 width, i64 height) : Image(Rect{0, 0, width, height}) {}
  Image(i64 width, i64 height, T value) : Image(Rect{0, 0, width, height}, value) {}

  Image(Image&&) noexcept = default;
  Image& operator=(Image&&) noexcept = default;
  Image(const Image&) = delete;
  Image& operator=(const Image&) = delete;

  View<T> view() { return View<T>(data_.get(), rect_, rect_.width); }
  View<const T> view() const { return View<const T>(data_.get(), rect_, rect_.width); }
  View<const T> cview() const { return view(); }

  T* data() { return data_.get(); }
  const T* data() const { return data_.get(); }
  const Rect& rect() const { return rect_; }
  i64 width() const { return rect_.width; }
  i64 height() const { return rect_.height; }
  T& operator()(i64 x, i64 y) { return data_[(y - rect_.y) * rect_.width + (x - rect_.x)]; }
  const T& operator()(i64 x, i64 y) const { return data_[(y - rect_.y) * rect_.width + (x - rect_.x)]; }

  // A deep copy.
  Image clone() const {
    Image out(rect_);
    if (!rect_.empty()) std::memcpy(out.data(), data(), sizeof(T) * static_cast<std::size_t>(rect_.area()));
    return out;
  }

 private:
  std::unique_ptr<T[]> data_;
  Rect rect_{};
};

// Copies the pixels of src that lie in dst.rect() (dst.rect() must lie inside src.rect()).
template <class T>
void copy_pixels(View<const T> src, View<T> dst) {
  TESSERA_ASSERT(src.rect().contains(dst.rect()), "copy of ", dst.rect(), " from ", src.rect());
  for (i64 y = dst.y0(); y < dst.rect().bottom(); ++y)
    std::memcpy(dst.row(y), &src(dst.x0(), y), sizeof(T) * static_cast<std::size_t>(dst.width()));
}

// A view whose pixel type is known only at run time.
struct AnyView {
  void* data = nullptr;
  PixelType type = PixelType::U8;
  Rect rect{};
  i64 stride = 0;  // in elements

  template <class T>
  static AnyView of(View<T> v) {
    return AnyView{const_cast<void*>(static_cast<const void*>(v.data())), pixel_type_of<T>, v.rect(), v.stride()};
  }
  template <class T>
  View<T> as() const {
    TESSERA_ASSERT(type == pixel_type_of<T>, "view holds ", pixel_type_name(type), ", asked for ",
                   pixel_type_name(pixel_type_of<T>));
    return View<T>(static_cast<T*>(data), rect, stride);
  }
};

}  // namespace tessera
