#include "tessera/raster/remap.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <limits>
#include <sstream>
#include <vector>

#include "tessera/core/error.hpp"
#include "tessera/core/simd.hpp"

namespace tessera::raster {

Interpolation parse_interpolation(const std::string& name) {
  std::string n = name;
  std::transform(n.begin(), n.end(), n.begin(), [](unsigned char c) { return std::tolower(c); });
  if (n == "bilinear") return Interpolation::Bilinear;
  if (n == "bicubic") return Interpolation::Bicubic;
  fail_input("unknown interpolation '", name, "': expected bilinear or bicubic");
}

const char* interpolation_name(Interpolation interp) {
  return interp == Interpolation::Bilinear ? "bilinear" : "bicubic";
}

void RemapOptions::validate() const {
  if (!(cubic_a >= -1.0f && cubic_a < 0.0f)) fail_input("remap option cubic_a = ", cubic_a, ": must lie in [-1, 0)");
  stream.validate();
}

std::string RemapSummary::brief() const {
  std::ostringstream out;
  out << "remapped " << output_pixels << " pixels per band in " << stream.tiles << " tiles (" << empty_tiles
      << " outside the source), largest source window " << largest_window << " px, " << stream.seconds << " s; "
      << stream.brief();
  return out.str();
}

void RemapScratch::resize(std::size_t n) {
  if (offset.size() < n) offset.resize(n), fx.resize(n), fy.resize(n), fast.resize(n);
}

namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

// Taps before and after floor(x) that the interpolation reads.
constexpr i64 taps_before(Interpolation interp) { return interp == Interpolation::Bilinear ? 0 : 1; }
constexpr i64 taps_after(Interpolation interp) { return interp == Interpolation::Bilinear ? 1 : 2; }

// Keys' cubic convolution weights for the taps at floor(x) - 1 .. floor(x) + 2
// of a sample at fraction f in [0, 1). At f = 0 they are exactly (0, 1, 0, 0).
inline void cubic_weights(float f, float a, float w[4]) {
  const float g = 1.0f - f;
  w[0] = a * f * g * g;
  w[1] = ((a + 2.0f) * f - (a + 3.0f)) * f * f + 1.0f;
  w[2] = ((a + 2.0f) * g - (a + 3.0f)) * g * g + 1.0f;
  w[3] = a * g * f * f;
}

// The general path, for samples whose taps are not all inside src (raster
// borders) or whose fast result was NaN. Taps with zero weight do not touch
// the sample; they enter the sum with their value when it is a finite pixel
// of src, else with 0, so that the arithmetic equals the fast path's exactly.
template <bool kHasNodata>
float sample_general(View<const float> src, float nodata, float x, float y, Interpolation interp, float cubic_a) {
  if (!(std::isfinite(x) && std::isfinite(y))) return kNaN;
  // Far-off coordinates: outside the source whatever the interpolation.
  const Rect& r = src.rect();
  if (x < static_cast<float>(r.x) - 3.0f || x > static_cast<float>(r.right()) + 2.0f ||
      y < static_cast<float>(r.y) - 3.0f || y > static_cast<float>(r.bottom()) + 2.0f)
    return kNaN;
  const float flx = std::floor(x), fly = std::floor(y);
  const i64 ix = static_cast<i64>(flx), iy = static_cast<i64>(fly);
  const float fx = x - flx, fy = y - fly;
  const int n = interp == Interpolation::Bilinear ? 2 : 4;
  const i64 first = -taps_before(interp);
  float wx[4], wy[4];
  if (interp == Interpolation::Bilinear) {
    wx[0] = 1.0f - fx, wx[1] = fx, wy[0] = 1.0f - fy, wy[1] = fy;
  } else {
    cubic_weights(fx, cubic_a, wx);
    cubic_weights(fy, cubic_a, wy);
  }
  float p[4][4];
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) {
      const i64 sx = ix + first + i, sy = iy + first + j;
      const bool touched = wx[i] != 0.0f && wy[j] != 0.0f;
      const bool inside = r.contains(sx, sy);
      const float v = inside ? src(sx, sy) : kNaN;
      const bool valid = inside && !std::isnan(v) && !(kHasNodata && v == nodata);
      if (touched && !valid) return kNaN;
      p[j][i] = (inside && !std::isnan(v)) ? v : 0.0f;
    }
  }
  if (interp == Interpolation::Bilinear) {
    const float top = wx[0] * p[0][0] + wx[1] * p[0][1];
    const float bottom = wx[0] * p[1][0] + wx[1] * p[1][1];
    return wy[0] * top + wy[1] * bottom;
  }
  float acc = 0.0f;
  for (int j = 0; j < 4; ++j) {
    const float row = wx[0] * p[j][0] + wx[1] * p[j][1] + wx[2] * p[j][2] + wx[3] * p[j][3];
    acc += wy[j] * row;
  }
  return acc;
}

template <bool kHasNodata>
void bilinear_tile(View<const float> src, float nodata, View<const float> map_x, View<const float> map_y,
                   View<float> out) {
  const Rect& r = src.rect();
  // Fast path: both taps inside src in x and y, i.e. r.x <= x < r.right() - 1
  // (comparisons with NaN fail, so NaN maps take the general path).
  const float lo_x = static_cast<float>(r.x), hi_x = static_cast<float>(r.right() - 1);
  const float lo_y = static_cast<float>(r.y), hi_y = static_cast<float>(r.bottom() - 1);
  const float* base = r.empty() ? nullptr : &src(r.x, r.y);
  const i64 stride = src.stride();
  for (i64 y = out.y0(); y < out.rect().bottom(); ++y) {
    const float* mx = map_x.row(y);
    const float* my = map_y.row(y);
    float* o = out.row(y);
    for (i64 i = 0; i < out.width(); ++i) {
      const float sx = mx[i], sy = my[i];
      if (sx >= lo_x && sx < hi_x && sy >= lo_y && sy < hi_y) {
        // sx >= r.x >= 0, so truncation is floor.
        const i64 ix = static_cast<i64>(sx), iy = static_cast<i64>(sy);
        const float fx = sx - static_cast<float>(ix), fy = sy - static_cast<float>(iy);
        const float* p = base + (iy - r.y) * stride + (ix - r.x);
        const float p00 = p[0], p01 = p[1], p10 = p[stride], p11 = p[stride + 1];
        const float gx = 1.0f - fx;
        const float top = gx * p00 + fx * p01;
        const float bottom = gx * p10 + fx * p11;
        float v = (1.0f - fy) * top + fy * bottom;
        if constexpr (kHasNodata) {
          const bool bad = p00 == nodata || (fx != 0.0f && p01 == nodata) ||
                           (fy != 0.0f && (p10 == nodata || (fx != 0.0f && p11 == nodata)));
          if (bad) v = kNaN;
          else if (std::isnan(v)) v = sample_general<kHasNodata>(src, nodata, sx, sy, Interpolation::Bilinear, 0.f);
        } else {
          if (std::isnan(v)) v = sample_general<kHasNodata>(src, nodata, sx, sy, Interpolation::Bilinear, 0.f);
        }
        o[i] = v;
      } else {
        o[i] = sample_general<kHasNodata>(src, nodata, sx, sy, Interpolation::Bilinear, 0.f);
      }
    }
  }
}

// Without nodata, the bilinear kernel runs in three passes per row so that
// the compiler can vectorize the first two (AVX2 gathers where the CPU has
// them, chosen at run time; the arithmetic is the same on every path, no FMA):
//   1. per pixel: fast-path test, tap offset in src, fractions;
//   2. per pixel: the 4-tap interpolation (slow pixels read offset 0, a
//      harmless valid pixel, and are overwritten next);
//   3. pixels off the fast path or with a NaN result take sample_general.
TESSERA_SIMD_CLONES_AVX2
void bilinear_plan_row(const float* __restrict mx, const float* __restrict my, i64 n, float lo_x, float hi_x,
                       float lo_y, float hi_y, std::int32_t origin_x, std::int32_t origin_y, std::int32_t stride,
                       std::int32_t* __restrict offset, float* __restrict fxo, float* __restrict fyo,
                       std::uint8_t* __restrict fast) {
  for (i64 i = 0; i < n; ++i) {
    const float sx = mx[i], sy = my[i];
    const bool in = (sx >= lo_x) & (sx < hi_x) & (sy >= lo_y) & (sy < hi_y);
    const float cx = in ? sx : lo_x, cy = in ? sy : lo_y;
    // cx >= lo_x >= 0, so truncation is floor.
    const auto jx = static_cast<std::int32_t>(cx), jy = static_cast<std::int32_t>(cy);
    fxo[i] = cx - static_cast<float>(jx);
    fyo[i] = cy - static_cast<float>(jy);
    offset[i] = (jy - origin_y) * stride + (jx - origin_x);
    fast[i] = in;
  }
}

TESSERA_SIMD_CLONES_AVX2
void bilinear_gather_row(const float* __restrict base, std::int32_t stride, i64 n,
                         const std::int32_t* __restrict offset, const float* __restrict fxa,
                         const float* __restrict fya, float* __restrict o) {
  for (i64 i = 0; i < n; ++i) {
    const std::int32_t k = offset[i];
    const float p00 = base[k], p01 = base[k + 1], p10 = base[k + stride], p11 = base[k + stride + 1];
    const float fx = fxa[i], fy = fya[i];
    const float gx = 1.0f - fx;
    const float top = gx * p00 + fx * p01;
    const float bottom = gx * p10 + fx * p11;
    o[i] = (1.0f - fy) * top + fy * bottom;
  }
}

// True when the vectorized path applies: src is at least 2 x 2 (the slow
// pixels' dummy taps read src's top-left 2 x 2) and 32-bit offsets address it.
bool fits_int32(View<const float> src) {
  const Rect& r = src.rect();
  constexpr i64 lim = (i64{1} << 31) - 2;
  return r.width >= 2 && r.height >= 2 && r.x >= 0 && r.y >= 0 && r.right() < lim && r.bottom() < lim && src.stride() * (r.height + 1) < lim;
}

void bilinear_tile_rows(View<const float> src, View<const float> map_x, View<const float> map_y, View<float> out,
                        RemapScratch& scratch) {
  const Rect& r = src.rect();
  const float lo_x = static_cast<float>(r.x), hi_x = static_cast<float>(r.right() - 1);
  const float lo_y = static_cast<float>(r.y), hi_y = static_cast<float>(r.bottom() - 1);
  const float* base = &src(r.x, r.y);
  const auto stride = static_cast<std::int32_t>(src.stride());
  const i64 n = out.width();
  scratch.resize(static_cast<std::size_t>(n));
  for (i64 y = out.y0(); y < out.rect().bottom(); ++y) {
    const float* mx = map_x.row(y);
    const float* my = map_y.row(y);
    float* o = out.row(y);
    bilinear_plan_row(mx, my, n, lo_x, hi_x, lo_y, hi_y, static_cast<std::int32_t>(r.x),
                      static_cast<std::int32_t>(r.y), stride, scratch.offset.data(), scratch.fx.data(),
                      scratch.fy.data(), scratch.fast.data());
    bilinear_gather_row(base, stride, n, scratch.offset.data(), scratch.fx.data(), scratch.fy.data(), o);
    for (i64 i = 0; i < n; ++i)
      if (!scratch.fast[static_cast<std::size_t>(i)] || std::isnan(o[i]))
        o[i] = sample_general<false>(src, 0.0f, mx[i], my[i], Interpolation::Bilinear, 0.f);
  }
}

template <bool kHasNodata>
void bicubic_tile(View<const float> src, float nodata, View<const float> map_x, View<const float> map_y,
                  View<float> out, float a) {
  const Rect& r = src.rect();
  // Fast path: taps floor(x) - 1 .. floor(x) + 2 inside src.
  const float lo_x = static_cast<float>(r.x + 1), hi_x = static_cast<float>(r.right() - 2);
  const float lo_y = static_cast<float>(r.y + 1), hi_y = static_cast<float>(r.bottom() - 2);
  const i64 stride = src.stride();
  for (i64 y = out.y0(); y < out.rect().bottom(); ++y) {
    const float* mx = map_x.row(y);
    const float* my = map_y.row(y);
    float* o = out.row(y);
    for (i64 i = 0; i < out.width(); ++i) {
      const float sx = mx[i], sy = my[i];
      if (sx >= lo_x && sx < hi_x && sy >= lo_y && sy < hi_y) {
        const i64 ix = static_cast<i64>(sx), iy = static_cast<i64>(sy);
        const float fx = sx - static_cast<float>(ix), fy = sy - static_cast<float>(iy);
        float wx[4], wy[4];
        cubic_weights(fx, a, wx);
        cubic_weights(fy, a, wy);
        const float* p = &src(ix - 1, iy - 1);
        float acc = 0.0f;
        bool bad = false;
        for (int j = 0; j < 4; ++j, p += stride) {
          const float row = wx[0] * p[0] + wx[1] * p[1] + wx[2] * p[2] + wx[3] * p[3];
          acc += wy[j] * row;
          if constexpr (kHasNodata) {
            if (wy[j] != 0.0f)
              for (int k = 0; k < 4; ++k) bad |= (wx[k] != 0.0f && p[k] == nodata);
          }
        }
        if (bad) acc = kNaN;
        else if (std::isnan(acc)) acc = sample_general<kHasNodata>(src, nodata, sx, sy, Interpolation::Bicubic, a);
        o[i] = acc;
      } else {
        o[i] = sample_general<kHasNodata>(src, nodata, sx, sy, Interpolation::Bicubic, a);
      }
    }
  }
}

}  // namespace

namespace {
// Min/max of the finite (x, y) pairs of one row, folded into lo/hi. Non-finite
// pairs are replaced by +-inf so the reduction vectorizes (OpenMP SIMD).
TESSERA_SIMD_CLONES_AVX2
void row_bounds(const float* __restrict mx, const float* __restrict my, i64 n, float& lo_x, float& hi_x, float& lo_y,
                float& hi_y) {
  constexpr float inf = std::numeric_limits<float>::infinity();
  float a = lo_x, b = hi_x, c = lo_y, d = hi_y;
#pragma omp simd reduction(min : a, c) reduction(max : b, d)
  for (i64 i = 0; i < n; ++i) {
    const float sx = mx[i], sy = my[i];
    // |v| < inf is false for NaN and for +-inf.
    const bool ok = (std::fabs(sx) < inf) & (std::fabs(sy) < inf);
    a = std::min(a, ok ? sx : inf);
    b = std::max(b, ok ? sx : -inf);
    c = std::min(c, ok ? sy : inf);
    d = std::max(d, ok ? sy : -inf);
  }
  lo_x = a, hi_x = b, lo_y = c, hi_y = d;
}
}  // namespace

Rect remap_source_window(View<const float> map_x, View<const float> map_y, const Rect& source_extent,
                         Interpolation interpolation) {
  TESSERA_ASSERT(map_x.rect() == map_y.rect(), "map bands cover ", map_x.rect(), " and ", map_y.rect());
  float min_x = std::numeric_limits<float>::infinity(), max_x = -min_x;
  float min_y = min_x, max_y = -min_x;
  for (i64 y = map_x.y0(); y < map_x.rect().bottom(); ++y)
    row_bounds(map_x.row(y), map_y.row(y), map_x.width(), min_x, max_x, min_y, max_y);
  if (!(min_x <= max_x)) return Rect{source_extent.x, source_extent.y, 0, 0};
  // Clamp before converting so that huge coordinates cannot overflow.
  const double limit = 1e15;
  auto to_i64 = [&](float v) { return static_cast<i64>(std::floor(std::clamp(static_cast<double>(v), -limit, limit))); };
  const i64 x0 = to_i64(min_x) - taps_before(interpolation), x1 = to_i64(max_x) + taps_after(interpolation);
  const i64 y0 = to_i64(min_y) - taps_before(interpolation), y1 = to_i64(max_y) + taps_after(interpolation);
  return Rect{x0, y0, x1 - x0 + 1, y1 - y0 + 1}.intersect(source_extent);
}

void remap_tile(View<const float> src, std::optional<float> nodata, View<const float> map_x,
                View<const float> map_y, View<float> out, Interpolation interpolation, float cubic_a,
                RemapScratch* scratch) {
  TESSERA_ASSERT(map_x.rect() == out.rect() && map_y.rect() == out.rect(), "map ", map_x.rect(), " / ",
                 map_y.rect(), " does not cover the output tile ", out.rect());
  const bool has_nodata = nodata.has_value() && !std::isnan(*nodata);
  const float nd = has_nodata ? *nodata : 0.0f;
  if (interpolation == Interpolation::Bilinear) {
    if (has_nodata) bilinear_tile<true>(src, nd, map_x, map_y, out);
    else if (fits_int32(src)) {
      RemapScratch own;
      bilinear_tile_rows(src, map_x, map_y, out, scratch ? *scratch : own);
    }
    else bilinear_tile<false>(src, nd, map_x, map_y, out);
  } else {
    if (has_nodata) bicubic_tile<true>(src, nd, map_x, map_y, out, cubic_a);
    else bicubic_tile<false>(src, nd, map_x, map_y, out, cubic_a);
  }
}

RemapSummary remap(const RasterSource& src, const RasterSource& map, RasterSink& out, const RemapOptions& options) {
  options.validate();
  const RasterInfo si = src.info(), mi = map.info(), oi = out.info();
  if (mi.bands != 2)
    fail_input("remap: map '", map.describe(), "' has ", mi.bands, " bands: an x/y map has exactly 2 (x, y)");
  if (oi.width != mi.width || oi.height != mi.height)
    fail_input("remap: output '", out.describe(), "' is ", oi.width, " x ", oi.height, " but the map '",
               map.describe(), "' is ", mi.width, " x ", mi.height, ": they must match");
  if (oi.bands != si.bands)
    fail_input("remap: output '", out.describe(), "' has ", oi.bands, " bands but the source '", src.describe(),
               "' has ", si.bands);
  if (oi.type != PixelType::F32)
    fail_input("remap: output '", out.describe(), "' is ", pixel_type_name(oi.type), ": it must be f32");
  if (si.width <= 0 || si.height <= 0) fail_input("remap: source '", src.describe(), "' is empty");

  std::optional<float> nodata;
  if (si.nodata && !is_floating(si.type)) nodata = static_cast<float>(*si.nodata);
  const Interpolation interp = options.interpolation;
  const float a = options.cubic_a;
  const int bands = si.bands;
  const Rect source_extent = si.extent();
  struct Windows {
    i64 largest = 0, empty = 0;
    void operator+=(const Windows& o) { largest = std::max(largest, o.largest), empty += o.empty; }
  };
  // Each output pixel depends on its own map value only: any tile size gives
  // the same result, so the engine may shrink tiles to fit the budget.
  const Kernel<Windows, RemapScratch> kernel{
      .spec = {.name = "remap",
               .inputs = {{.name = "map", .bands = 2, .halo = 0, .edge = EdgePolicy::Nodata, .in_plan = true},
                          {.name = "source", .bands = bands, .edge = EdgePolicy::Nodata, .window = Window::Planned}},
               .outputs = {{.name = "remapped", .bands = bands}},
               .min_tile = 16},
      .plan =
          [=](const PlanContext& p) {
            return TilePlan{.windows = {Rect{}, remap_source_window(p.in.get<float>(0, 0), p.in.get<float>(0, 1),
                                                                    source_extent, interp)}};
          },
      .run =
          [=](const auto& ctx, const TileInputs& in, const TileOutputs& outs) {
            const View<const float> mx = in.get<float>(0, 0), my = in.get<float>(0, 1);
            for (int b = 0; b < bands; ++b)
              remap_tile(in.get<float>(1, b), nodata, mx, my, outs.get<float>(0, b), interp, a, &ctx.state);
            const i64 area = ctx.plan.windows[1].area();
            return Windows{area, area == 0};
          }};

  StreamOptions so = options.stream;
  so.extent = Rect{0, 0, oi.width, oi.height};
  const auto result = stream(kernel, {&map, &src}, {&out}, so);
  RemapSummary summary;
  summary.stream = result.stream;
  summary.output_pixels = oi.width * oi.height;
  summary.largest_window = result.summary.largest;
  summary.empty_tiles = result.summary.empty;
  return summary;
}

}  // namespace tessera::raster
