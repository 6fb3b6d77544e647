#include "tessera/raster/morphology.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "tessera/core/error.hpp"

namespace tessera::raster {
namespace {

// The running extreme over windows [i - r, i + r] of line[0 .. n), written to
// out[k] for k = first .. first + count - 1 (window clipped to the line).
// Values are already mapped so that "better" = smaller (NaN replaced by +inf).
// van Herk / Gil-Werman: blocks of w = 2r + 1, prefix and suffix minima per
// block; the window [i - r, i + r] spans the end of one block and the start
// of the next: min(suffix[i - r], prefix[i + r]).
void running_min(const std::vector<float>& line, i64 r, i64 first, i64 count, float* out, std::vector<float>& prefix,
                 std::vector<float>& suffix) {
  const i64 n = static_cast<i64>(line.size());
  const i64 w = 2 * r + 1;
  // Padded by r on both sides with +inf, rounded up to whole blocks.
  const i64 padded = (n + 2 * r + w - 1) / w * w;
  constexpr float kInf = std::numeric_limits<float>::infinity();
  prefix.assign(static_cast<std::size_t>(padded), kInf);
  suffix.assign(static_cast<std::size_t>(padded), kInf);
  auto at = [&](i64 p) { return p >= r && p - r < n ? line[static_cast<std::size_t>(p - r)] : kInf; };
  for (i64 b = 0; b < padded; b += w) {
    float m = kInf;
    for (i64 p = b; p < b + w; ++p) prefix[static_cast<std::size_t>(p)] = m = std::min(m, at(p));
    m = kInf;
    for (i64 p = b + w - 1; p >= b; --p) suffix[static_cast<std::size_t>(p)] = m = std::min(m, at(p));
  }
  // Padded index of cell i is i + r; its window is [i, i + 2r] padded.
  for (i64 k = 0; k < count; ++k) {
    const i64 lo = first + k, hi = lo + 2 * r;
    out[k] = std::min(suffix[static_cast<std::size_t>(lo)], prefix[static_cast<std::size_t>(hi)]);
  }
}

// sign = +1: minimum; -1: maximum (by negating).
void extreme_filter(View<const float> in, View<float> out, i64 radius, float sign, const char* what) {
  if (radius < 0) fail_input(what, ": radius ", radius, " must be >= 0");
  if (!in.rect().contains(out.rect()))
    fail_input(what, ": the output rect ", out.rect(), " is not inside the input's ", in.rect());
  if (out.empty()) return;
  constexpr float kInf = std::numeric_limits<float>::infinity();
  const Rect& ir = in.rect();
  const Rect& orr = out.rect();
  // Row pass over every input row the columns need: the row extremes of the
  // output's columns.
  const i64 y0 = std::max(ir.y, orr.y - radius), y1 = std::min(ir.bottom(), orr.bottom() + radius);
  Image<float> rows(Rect{orr.x, y0, orr.width, y1 - y0});
  std::vector<float> line(static_cast<std::size_t>(ir.width)), prefix, suffix, column, result;
  for (i64 y = y0; y < y1; ++y) {
    for (i64 x = 0; x < ir.width; ++x) {
      const float v = in(ir.x + x, y);
      line[static_cast<std::size_t>(x)] = std::isnan(v) ? kInf : sign * v;
    }
    running_min(line, radius, orr.x - ir.x, orr.width, &rows(orr.x, y), prefix, suffix);
  }
  column.resize(static_cast<std::size_t>(y1 - y0));
  result.resize(static_cast<std::size_t>(orr.height));
  for (i64 x = orr.x; x < orr.right(); ++x) {
    for (i64 y = y0; y < y1; ++y) column[static_cast<std::size_t>(y - y0)] = rows(x, y);
    running_min(column, radius, orr.y - y0, orr.height, result.data(), prefix, suffix);
    for (i64 k = 0; k < orr.height; ++k) {
      const float v = result[static_cast<std::size_t>(k)];
      out(x, orr.y + k) = v == kInf ? std::numeric_limits<float>::quiet_NaN() : sign * v;
    }
  }
}

}  // namespace

void min_filter(View<const float> in, View<float> out, i64 radius) { extreme_filter(in, out, radius, 1.0f, "min_filter"); }
void max_filter(View<const float> in, View<float> out, i64 radius) { extreme_filter(in, out, radius, -1.0f, "max_filter"); }

}  // namespace tessera::raster
