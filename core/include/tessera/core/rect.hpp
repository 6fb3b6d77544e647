// Rect: an axis-aligned rectangle of pixels in global (chip) coordinates.
//
// Conventions (DESIGN.md section 3): x is the column, y the row; the centre of
// the top-left pixel of a chip is (0, 0). A Rect covers the pixels
// x in [x, x + width), y in [y, y + height). All sizes and offsets are 64-bit
// so that chips far larger than 2^31 pixels are addressed without overflow.
// An empty Rect has width <= 0 or height <= 0; intersections of disjoint
// rectangles are empty (never negative-sized garbage that grows outward).
#pragma once

#include <algorithm>
#include <cstdint>
#include <ostream>
#include <string>

namespace tessera {

using i64 = std::int64_t;

struct Rect {
  i64 x = 0;
  i64 y = 0;
  i64 width = 0;
  i64 height = 0;

  constexpr i64 right() const { return x + width; }    // exclusive
  constexpr i64 bottom() const { return y + height; }  // exclusive
  constexpr bool empty() const { return width <= 0 || height <= 0; }
  constexpr i64 area() const { return empty() ? 0 : width * height; }

  constexpr bool contains(i64 px, i64 py) const {
    return px >= x && px < right() && py >= y && py < bottom();
  }
  constexpr bool contains(const Rect& r) const {
    return r.empty() || (r.x >= x && r.y >= y && r.right() <= right() && r.bottom() <= bottom());
  }
  // The common part; an empty Rect (width/height 0) when they do not meet.
  constexpr Rect intersect(const Rect& r) const {
    const i64 x0 = std::max(x, r.x), y0 = std::max(y, r.y);
    const i64 x1 = std::min(right(), r.right()), y1 = std::min(bottom(), r.bottom());
    if (x1 <= x0 || y1 <= y0) return Rect{x0, y0, 0, 0};
    return Rect{x0, y0, x1 - x0, y1 - y0};
  }
  // The smallest Rect holding both (an empty operand is ignored).
  constexpr Rect unite(const Rect& r) const {
    if (empty()) return r;
    if (r.empty()) return *this;
    const i64 x0 = std::min(x, r.x), y0 = std::min(y, r.y);
    return Rect{x0, y0, std::max(right(), r.right()) - x0, std::max(bottom(), r.bottom()) - y0};
  }
  // Grown by m pixels on every side (m may be negative).
  constexpr Rect expanded(i64 m) const { return Rect{x - m, y - m, width + 2 * m, height + 2 * m}; }
  constexpr Rect expanded(i64 left, i64 top, i64 right_, i64 bottom_) const {
    return Rect{x - left, y - top, width + left + right_, height + top + bottom_};
  }
  constexpr Rect translated(i64 dx, i64 dy) const { return Rect{x + dx, y + dy, width, height}; }

  friend constexpr bool operator==(const Rect&, const Rect&) = default;
};

std::string to_string(const Rect& r);  // "[x=.. y=.. w=.. h=..]"
std::ostream& operator<<(std::ostream& out, const Rect& r);

}  // namespace tessera
