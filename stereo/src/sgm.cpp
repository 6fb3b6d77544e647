// SGM driver: validation, census / intensity preparation, the two
// aggregation passes over recomputed costs, winner-takes-all, left-right
// check and speckle removal. The hot row loops live in sgm_<isa>.cpp.
#include "tessera/stereo/sgm.hpp"

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <memory>
#include <sstream>
#include <vector>

#include "sgm_simd.hpp"
#include "tessera/core/arena.hpp"
#include "tessera/core/error.hpp"
#include "tessera/core/reduce.hpp"
#include "tessera/core/timer.hpp"


namespace tessera::stereo {

using detail::kLanes;
using detail::kPadCost;
using u8 = std::uint8_t;
using u16 = std::uint16_t;

std::string sgm_cost_name(SgmCost c) { return c == SgmCost::Census ? "census" : "ad-grad"; }

SgmCost parse_sgm_cost(const std::string& name) {
  if (name == "census") return SgmCost::Census;
  if (name == "ad-grad") return SgmCost::AdGradient;
  fail_input("unknown SGM cost '", name, "': allowed are census, ad-grad");
}

std::string simd_path_name(SimdPath p) {
  switch (p) {
    case SimdPath::Auto: return "auto";
    case SimdPath::Portable: return "portable";
    case SimdPath::Avx2: return "avx2";
    case SimdPath::Avx512: return "avx512";
  }
  return "?";
}

SimdPath parse_simd_path(const std::string& name) {
  for (SimdPath p : {SimdPath::Auto, SimdPath::Portable, SimdPath::Avx2, SimdPath::Avx512})
    if (simd_path_name(p) == name) return p;
  fail_input("unknown SIMD path '", name, "': allowed are auto, portable, avx2, avx512");
}

bool simd_path_supported(SimdPath p) {
  switch (p) {
    case SimdPath::Auto:
    case SimdPath::Portable: return true;
    case SimdPath::Avx2:
      return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("bmi2") && __builtin_cpu_supports("popcnt");
    case SimdPath::Avx512:
      return simd_path_supported(SimdPath::Avx2) && __builtin_cpu_supports("avx512f") &&
             __builtin_cpu_supports("avx512bw") && __builtin_cpu_supports("avx512vl") &&
             __builtin_cpu_supports("avx512dq");
  }
  return false;
}

SimdPath best_simd_path() {
#ifdef TESSERA_SIMD_PORTABLE
  return SimdPath::Portable;
#else
  if (simd_path_supported(SimdPath::Avx512)) return SimdPath::Avx512;
  if (simd_path_supported(SimdPath::Avx2)) return SimdPath::Avx2;
  return SimdPath::Portable;
#endif
}

void SgmOptions::validate() const {
  if (dmin > dmax) fail_input("sgm option dmin = ", dmin, ": must be <= dmax = ", dmax);
  if (dmin < -2000) fail_input("sgm option dmin = ", dmin, ": must be >= -2000");
  if (dmax > 2000) fail_input("sgm option dmax = ", dmax, ": must be <= 2000");
  if (census_width < 3 || census_width > 9 || census_width % 2 == 0)
    fail_input("sgm option census_width = ", census_width, ": must be odd, 3..9");
  if (census_height < 3 || census_height > 7 || census_height % 2 == 0)
    fail_input("sgm option census_height = ", census_height, ": must be odd, 3..7");
  if (paths != 4 && paths != 8 && paths != 16) fail_input("sgm option paths = ", paths, ": must be 4, 8 or 16");
  if (p1 < 1) fail_input("sgm option p1 = ", p1, ": must be >= 1");
  if (p2 <= p1 || p2 > 1000) fail_input("sgm option p2 = ", p2, ": must be > p1 = ", p1, " and <= 1000");
  if (!(p2_gradient_scale >= 0 && p2_gradient_scale <= 255))
    fail_input("sgm option p2_gradient_scale = ", p2_gradient_scale, ": must lie in [0, 255]");
  if (std::isnan(intensity_min) != std::isnan(intensity_max))
    fail_input("sgm options intensity_min, intensity_max = [", intensity_min, ", ", intensity_max,
               "]: must be both set or both unset (NaN)");
  if (!std::isnan(intensity_min) &&
      !(std::isfinite(intensity_min) && std::isfinite(intensity_max) && intensity_max > intensity_min))
    fail_input("sgm options intensity_min, intensity_max = [", intensity_min, ", ", intensity_max,
               "]: must be finite with max > min");
  if (!(uniqueness_ratio >= 0 && uniqueness_ratio < 1))
    fail_input("sgm option uniqueness_ratio = ", uniqueness_ratio, ": must lie in [0, 1)");
  if (std::isnan(lr_max_diff))
    fail_input("sgm option lr_max_diff = ", lr_max_diff, ": must be a number (negative disables the check)");
  if (speckle_max_size < 0) fail_input("sgm option speckle_max_size = ", speckle_max_size, ": must be >= 0");
  if (!(speckle_max_diff >= 0 && speckle_max_diff <= 100))
    fail_input("sgm option speckle_max_diff = ", speckle_max_diff, ": must lie in [0, 100]");
}

std::string SgmSummary::brief() const {
  std::ostringstream o;
  const double mde = seconds_total > 0 ? double(width) * double(height) * disparities / seconds_total / 1e6 : 0;
  o << "SGM " << width << "x" << height << " D=" << disparities << " paths=" << paths << " simd=" << simd_path_name(simd)
    << ": valid " << valid << ", rejected border " << rejected_border << " uniqueness " << rejected_uniqueness
    << " lr " << rejected_lr << " speckle " << rejected_speckle << " input " << rejected_input << "; " << seconds_total
    << " s (" << mde << " MDE/s)";
  return o.str();
}

namespace {

// The path set of an option: index into detail::kRowDx / kRowDy.
int path_set(int paths) { return paths == 4 ? 0 : paths == 8 ? 1 : 2; }

// Census strings of up to 63 bits in 16-bit planes.
int census_planes(const SgmOptions& o) { return (o.census_width * o.census_height - 1 + 15) / 16; }

struct RowPathBuffers {
  u16* path[2];      // one per row parity when ry = 2; from the first slot
  u16* path_min[2];
  u16* ring;         // dx > 0
  u16 *pred_min, *pred_min_p2;
};

struct Buffers {
  u8 *inten_l, *inten_r, *valid_l, *valid_r, *grad_l, *grad_r;
  u16* census_l[detail::kMaxCensusPlanes];  // census planes of the views
  u16* census_r[detail::kMaxCensusPlanes];
  u16* plane_r[detail::kMaxCensusPlanes];   // of the right row at i = x + d
  u8 *inten_row, *grad_row;
  u16 *sum, *sum_row, *cost, *floor, *lane_pad;
  RowPathBuffers rows[detail::kMaxRowPaths];
  u16 *horizontal[2], *zero, *h_p2;
  u16 *best, *best_cost, *second, *below, *above, *right_min, *right_best, *window_min, *window_best;
  u8* winner_valid;
  u16 *right_below, *right_above, *match_floor;
  int* lr_index;
  float* lr_right;
  float *disp, *rdisp;
  u8* speckle_buf;
  short* speckle_img;
};

// u16 entries of a path row buffer: W + 2 * kPadPixels slots of dp lanes.
std::size_t path_row_size(i64 W, std::size_t path_stride) {
  return static_cast<std::size_t>(W + 2 * detail::kPadPixels) * path_stride;
}

std::size_t speckle_buffer_bytes(i64 w, i64 h) {
  return static_cast<std::size_t>(w * h) * (sizeof(cv::Point_<short>) + sizeof(int) + sizeof(uchar));
}

Buffers carve(Arena& arena, i64 W, i64 H, i64 Wr, i64 Hr, int dp, const SgmOptions& o) {
  Buffers b{};
  const std::size_t n = static_cast<std::size_t>(W * H), nr = static_cast<std::size_t>(Wr * Hr);
  const std::size_t row = static_cast<std::size_t>(W + dp), stride = static_cast<std::size_t>(dp);
  b.inten_l = arena.take<u8>(n);
  b.inten_r = arena.take<u8>(nr);
  b.valid_l = arena.take<u8>(n);
  b.valid_r = arena.take<u8>(nr);
  if (o.cost == SgmCost::Census) {
    for (int k = 0; k < census_planes(o); ++k) {
      b.census_l[k] = arena.take<u16>(n);
      b.census_r[k] = arena.take<u16>(nr + row);  // + zeros: read in place past the last row (cost_row)
      b.plane_r[k] = arena.take<u16>(row);
    }
  } else {
    b.grad_l = arena.take<u8>(n);
    b.grad_r = arena.take<u8>(nr);
    b.inten_row = arena.take<u8>(row);
    b.grad_row = arena.take<u8>(row);
  }
  b.sum = arena.take<u16>(n * dp);
  b.sum_row = arena.take<u16>(static_cast<std::size_t>(W) * dp);
  b.cost = arena.take<u16>(static_cast<std::size_t>(W) * dp);
  b.floor = arena.take<u16>(row);
  b.lane_pad = arena.take<u16>(stride);
  // Path rows have kPadPixels slots before and after the row.
  const std::size_t path_stride = stride;
  const int set = path_set(o.paths);
  for (int k = 0; k < detail::kRowPathCount[set]; ++k) {
    for (int parity = 0; parity < detail::kRowDy[set][k]; ++parity) {
      b.rows[k].path[parity] = arena.take<u16>(path_row_size(W, path_stride));
      b.rows[k].path_min[parity] = arena.take<u16>(static_cast<std::size_t>(W));
    }
    const int dx = detail::kRowDx[set][k];
    if (dx > 0) b.rows[k].ring = arena.take<u16>(static_cast<std::size_t>(dx + 1) * path_stride);
    b.rows[k].pred_min = arena.take<u16>(static_cast<std::size_t>(W));
    b.rows[k].pred_min_p2 = arena.take<u16>(static_cast<std::size_t>(W));
  }
  b.horizontal[0] = arena.take<u16>(stride);
  b.horizontal[1] = arena.take<u16>(stride);
  b.zero = arena.take<u16>(stride);
  b.h_p2 = arena.take<u16>(static_cast<std::size_t>(W));
  b.best = arena.take<u16>(W);
  b.best_cost = arena.take<u16>(W);
  b.second = arena.take<u16>(W);
  b.below = arena.take<u16>(W);
  b.above = arena.take<u16>(W);
  b.right_min = arena.take<u16>(row);
  b.right_best = arena.take<u16>(row);
  b.window_min = arena.take<u16>(stride);
  b.window_best = arena.take<u16>(stride);
  b.winner_valid = arena.take<u8>(row);
  b.right_below = arena.take<u16>(row);
  b.right_above = arena.take<u16>(row);
  b.match_floor = arena.take<u16>(W);
  b.lr_index = arena.take<int>(W);
  b.lr_right = arena.take<float>(W);
  b.disp = arena.take<float>(n);
  b.rdisp = arena.take<float>(row * static_cast<std::size_t>(H));
  if (o.speckle_max_size > 0) {
    b.speckle_img = arena.take<short>(n);
    b.speckle_buf = arena.take<u8>(speckle_buffer_bytes(W, H));
  }
  return b;
}

int padded(int d) { return (d + kLanes - 1) / kLanes * kLanes; }

const detail::SgmKernels& kernels_for(SimdPath p) {
  switch (p) {
    case SimdPath::Avx512: return detail::avx512_kernels();
    case SimdPath::Avx2: return detail::avx2_kernels();
    default: return detail::portable_kernels();
  }
}

// The normalized intensity (0..255) of value v: lround((v - lo) * scale)
// clamped to 0..255, without the libm call. lround gives LONG_MIN (x86-64)
// for t >= 2^63, +inf and NaN, which the clamp made 0; kept as it was.
inline u8 normalized(double v, double lo, double scale) {
  const double t = (v - lo) * scale;
  if (!(t >= 0.5)) return 0;  // rounds to 0 or below, or NaN
  if (t >= 254.5) return t < 0x1p63 ? u8(255) : u8(0);
  const int r = static_cast<int>(t);  // t > 0: truncation, then half up
  return static_cast<u8>(r + (t - r >= 0.5));
}


// The integer views of normalize(): every pixel is valid.
template <class T>
void normalize_integers(View<const T> img, double lo, double scale, u8* inten, u8* valid) {
  const i64 W = img.width(), H = img.height();
  if constexpr (sizeof(T) <= 2) {
    constexpr std::size_t values = std::size_t{1} << (8 * sizeof(T));
    if (static_cast<std::size_t>(W * H) > values) {
      std::vector<u8> table(values);
      for (std::size_t v = 0; v < values; ++v) table[v] = normalized(static_cast<double>(v), lo, scale);
      for (i64 y = 0; y < H; ++y) {
        const T* row = img.row(img.y0() + y);
        for (i64 x = 0; x < W; ++x) inten[y * W + x] = table[row[x]];
      }
      std::fill_n(valid, W * H, u8(1));
      return;
    }
  }
  for (i64 y = 0; y < H; ++y) {
    const T* row = img.row(img.y0() + y);
    for (i64 x = 0; x < W; ++x) inten[y * W + x] = normalized(static_cast<double>(row[x]), lo, scale);
  }
  std::fill_n(valid, W * H, u8(1));
}

// Normalized intensity (0..255) and validity of every pixel of a view. For
// 8- and 16-bit views larger than their value range, a table of every value
// (the same formula) replaces the per-pixel libm lround; float rows go
// through the SIMD unit's loop (the same formula, vectorized).
template <class T>
void normalize(View<const T> img, double lo, double hi, u8* inten, u8* valid, detail::NormalizeFn normalize_f32) {
  const double scale = 255.0 / (hi - lo);
  const i64 W = img.width(), H = img.height();
  if constexpr (std::is_same_v<T, float>) {
    for (i64 y = 0; y < H; ++y)
      normalize_f32(img.row(img.y0() + y), static_cast<int>(W), lo, scale, inten + y * W, valid + y * W);
  } else {
    normalize_integers(img, lo, scale, inten, valid);
  }
}


// Census bit string of a cw x ch window (centre excluded), bit = neighbour
// darker than the centre, in 16-bit planes: window offset j (row-major,
// centre skipped) goes to plane j / 16. Only popcounts of xors of two such
// strings are used, so the order of bits inside a plane does not matter as
// long as both views use the same. The view's edges are replicated; the
// SIMD unit's census_row computes the planes of each row.
template <class T>
void census_transform(View<const T> img, int cw, int ch, u16* const* planes, detail::CensusRowFn<T> census_row) {
  const i64 W = img.width(), H = img.height();
  const int rw = cw / 2, rh = ch / 2;
  const std::size_t padded_width = static_cast<std::size_t>(W + 2 * rw);
  std::vector<T> rows(static_cast<std::size_t>(ch) * padded_width);
  for (i64 y = 0; y < H; ++y) {
    for (int dy = 0; dy < ch; ++dy) {
      const T* src = img.row(img.y0() + std::clamp<i64>(y + dy - rh, 0, H - 1));
      T* dst = rows.data() + static_cast<std::size_t>(dy) * padded_width;
      for (int i = 0; i < rw; ++i) {
        dst[i] = src[0];
        dst[rw + W + i] = src[W - 1];
      }
      std::copy(src, src + W, dst + rw);
    }
    u16* plane_rows[detail::kMaxCensusPlanes];
    for (int k = 0; k * 16 < cw * ch - 1; ++k) plane_rows[k] = planes[k] + y * W;
    census_row(rows.data(), padded_width, cw, ch, static_cast<int>(W), plane_rows);
  }
}

// Horizontal gradient of the normalized intensity, offset to 0..255.
void gradient_x(const u8* inten, i64 W, i64 H, u8* grad) {
  for (i64 y = 0; y < H; ++y) {
    const u8* r = inten + y * W;
    for (i64 x = 0; x < W; ++x) {
      const int a = r[std::min(x + 1, W - 1)], b = r[std::max<i64>(x - 1, 0)];
      grad[y * W + x] = static_cast<u8>((a - b) / 2 + 128);
    }
  }
}

}  // namespace

std::int64_t sgm_scratch_bytes(i64 left_width, i64 left_height, i64 right_width, i64 right_height,
                               const SgmOptions& options) {
  options.validate();
  Arena count;
  carve(count, left_width, left_height, right_width, right_height, padded(options.disparities()), options);
  return count.used();
}

template <class T>
SgmSummary sgm_match(View<const T> left, View<const T> right, View<float> disparity, const SgmOptions& options,
                     View<float> right_disparity, std::span<std::byte> scratch) {
  const Stopwatch total;
  options.validate();
  if (left.empty() || right.empty()) fail_input("sgm_match: empty view (left ", left.rect(), ", right ", right.rect(), ")");
  if (!left.rect().contains(disparity.rect()))
    fail_input("sgm_match: disparity rect ", disparity.rect(), " must lie inside the left view ", left.rect());
  if (!right_disparity.empty() && !right.rect().contains(right_disparity.rect()))
    fail_input("sgm_match: right disparity rect ", right_disparity.rect(), " must lie inside the right view ",
               right.rect());
  if (left.width() > (1 << 20) || left.height() > (1 << 20) || right.width() > (1 << 20))
    fail_input("sgm_match: views of ", left.rect(), " and ", right.rect(), " exceed 2^20 pixels on a side");
  const SimdPath path = options.simd == SimdPath::Auto ? best_simd_path() : options.simd;
  if (!simd_path_supported(path))
    fail_input("sgm option simd = ", simd_path_name(path), " is not supported by this CPU");
  const detail::SgmKernels& kern = kernels_for(path);

  const int W = static_cast<int>(left.width()), H = static_cast<int>(left.height());
  const int Wr = static_cast<int>(right.width()), Hr = static_cast<int>(right.height());
  const int D = options.disparities(), dp = padded(D), dmin = options.dmin;
  const int row_len = W + dp;
  const bool census = options.cost == SgmCost::Census;
  const u16 cost_max = census ? static_cast<u16>(options.census_width * options.census_height - 1) : u16(63);

  Arena counter;
  carve(counter, W, H, Wr, Hr, dp, options);
  const auto needed = static_cast<std::size_t>(counter.used());
  PageBuffer owned;  // uninitialised, huge pages: no memset or 4 KiB faults of the whole block
  if (scratch.size() < needed) {
    if (!scratch.empty())
      fail_input("sgm_match: scratch of ", scratch.size(), " bytes is too small, sgm_scratch_bytes() says ", needed);
    owned = PageBuffer(counter.used());
    scratch = std::span<std::byte>(owned.data(), needed);
  }
  Arena arena(scratch.data(), static_cast<i64>(scratch.size()));
  Buffers b = carve(arena, W, H, Wr, Hr, dp, options);

  SgmSummary summary;
  summary.width = W;
  summary.height = H;
  summary.disparities = D;
  summary.paths = options.paths;
  summary.simd = path;

  // Intensity normalization.
  double lo = options.intensity_min, hi = options.intensity_max;
  if (std::isnan(lo)) {
    const ValueRange r = value_range(left);
    lo = r.min;
    hi = r.max;
    if (!(hi > lo)) {
      lo = std::isfinite(lo) ? lo : 0.0;
      hi = lo + 1.0;
    }
  }
  normalize(left, lo, hi, b.inten_l, b.valid_l, kern.normalize_f32);
  normalize(right, lo, hi, b.inten_r, b.valid_r, kern.normalize_f32);
  if (census) {
    detail::CensusRowFn<T> row_fn;
    if constexpr (std::is_same_v<T, u8>) row_fn = kern.census_row_u8;
    else if constexpr (std::is_same_v<T, u16>) row_fn = kern.census_row_u16;
    else row_fn = kern.census_row_f32;
    census_transform(left, options.census_width, options.census_height, b.census_l, row_fn);
    census_transform(right, options.census_width, options.census_height, b.census_r, row_fn);
    for (int k = 0; k < census_planes(options); ++k)
      std::fill_n(b.census_r[k] + static_cast<std::size_t>(Wr) * Hr, row_len, u16(0));
  } else {
    gradient_x(b.inten_l, W, H, b.grad_l);
    gradient_x(b.inten_r, Wr, Hr, b.grad_r);
  }
  u16 p2_table[256];
  for (int i = 0; i < 256; ++i) {
    const double g = options.p2_gradient_scale;
    const double p2 = g > 0 ? options.p2 * g / (g + i) : options.p2;
    p2_table[i] = static_cast<u16>(std::max<long>(options.p1, std::lround(p2)));
  }
  summary.seconds_cost = total.seconds();
  const Stopwatch aggregation;

  const int set = path_set(options.paths);
  const int row_paths = detail::kRowPathCount[set];
  // The path rows are zeroed before each pass (reset_paths): the first rows
  // of a pass (no predecessor row) and the pad slots read zeros.
  const int path_stride = dp;
  const std::size_t path_row = path_row_size(W, static_cast<std::size_t>(path_stride));
  auto reset_paths = [&] {
    for (int k = 0; k < row_paths; ++k)
      for (int parity = 0; parity < detail::kRowDy[set][k]; ++parity)
        std::fill_n(b.rows[k].path[parity], path_row, u16(0));
  };
  std::fill_n(b.zero, dp, u16(0));
  for (int d = 0; d < dp; ++d) b.lane_pad[d] = d < D ? u16(0) : kPadCost;
  const int planes = census_planes(options);

  const i64 rx0 = right.x0(), ry0 = right.y0();
  const i64 first_rx = left.x0() + dmin;  // right x of index i = 0

  // The matching cost of row y into b.cost (W x dp).
  auto cost_row = [&](int y) {
    const i64 gy = left.y0() + y;
    const bool row_in_right = gy >= ry0 && gy < ry0 + Hr;
    // Indices i0 <= i < i1 have a right pixel (rx = first_rx + i); the rest
    // cost the maximum and see an empty census / intensity.
    const int i0 = row_in_right ? static_cast<int>(std::clamp<i64>(rx0 - first_rx, 0, row_len)) : 0;
    const int i1 = row_in_right ? static_cast<int>(std::clamp<i64>(rx0 + Wr - first_rx, i0, row_len)) : 0;
    // r0: the right pixel of index i0; 0 when no index has one, so that the
    // in-place read below (row_len entries from r0) stays inside the planes
    // even when the right view lies left of every match.
    const std::size_t r0 =
        row_in_right && i1 > i0 ? static_cast<std::size_t>((gy - ry0) * Wr + (first_rx + i0 - rx0)) : 0;
    std::fill_n(b.floor, row_len, cost_max);
    for (int i = i0; i < i1; ++i) b.floor[i] = b.valid_r[r0 + (i - i0)] ? u16(0) : cost_max;
    // When the row's right pixels start at index 0 (all but tiles clipped
    // on the left) the census planes are read in place: the entries from i1
    // to row_len (the next row's, or the zeros after the last row) have
    // floor = cost_max, and any Hamming distance of census strings is at
    // most cost_max, so they cost cost_max as the zeros of a copy would.
    const bool planes_in_place = i0 == 0;
    if (census) {
      if (!planes_in_place)
        for (int k = 0; k < planes; ++k) {
          std::fill_n(b.plane_r[k], row_len, u16(0));
          std::copy_n(b.census_r[k] + r0, i1 - i0, b.plane_r[k] + i0);
        }
    } else {
      std::fill_n(b.inten_row, row_len, u8(0));
      std::fill_n(b.grad_row, row_len, u8(0));
      std::copy_n(b.inten_r + r0, i1 - i0, b.inten_row + i0);
      std::copy_n(b.grad_r + r0, i1 - i0, b.grad_row + i0);
    }
    const u8* vl = b.valid_l + static_cast<std::size_t>(y) * W;
    if (census) {
      detail::CensusCostArgs a;
      a.width = W;
      a.dp = dp;
      a.disparities = D;
      a.planes = planes;
      for (int k = 0; k < planes; ++k) {
        a.left[k] = b.census_l[k] + static_cast<std::size_t>(y) * W;
        a.right[k] = planes_in_place ? b.census_r[k] + r0 : b.plane_r[k];
      }
      a.floor = b.floor;
      a.left_valid = vl;
      a.cost_max = cost_max;
      a.lane_pad = b.lane_pad;
      a.cost = b.cost;
      kern.census_cost(a);
      return;
    }
    {
      const u8* il = b.inten_l + static_cast<std::size_t>(y) * W;
      const u8* gl = b.grad_l + static_cast<std::size_t>(y) * W;
      for (int x = 0; x < W; ++x) {
        u16* out = b.cost + static_cast<std::size_t>(x) * dp;
        for (int d = 0; d < dp; ++d) {
          const int i = x + d;
          const int di = std::abs(int(il[x]) - int(b.inten_row[i]));
          const int dg = std::abs(int(gl[x]) - int(b.grad_row[i]));
          const u16 c = static_cast<u16>(std::min(di, 31) + std::min(2 * dg, 32));
          out[d] = std::max(c, b.floor[i]);
        }
      }
    }
    for (int x = 0; x < W; ++x) {
      u16* out = b.cost + static_cast<std::size_t>(x) * dp;
      if (!vl[x]) std::fill_n(out, D, cost_max);
      std::fill(out + D, out + dp, kPadCost);
    }
  };

  // Steps 3 and 4 on the final S of row y (second pass), into the rows of
  // b.disp and b.rdisp. cost_row(y) has just left the row's floor in b.floor.
  detail::WtaCounts counts;
  auto finish_row = [&](int y) {
    const i64 gy = left.y0() + y;
    const bool row_in_right = gy >= ry0 && gy < ry0 + Hr;
    detail::WtaArgs w;
    w.width = W;
    w.dp = dp;
    w.disparities = D;
    w.dmin = dmin;
    w.sum = b.sum_row;
    w.left_valid = b.valid_l + static_cast<std::size_t>(y) * W;
    w.right_begin = row_in_right ? static_cast<int>(std::clamp<i64>(rx0 - first_rx, 0, row_len)) : 0;
    w.right_end = row_in_right ? static_cast<int>(std::clamp<i64>(rx0 + Wr - first_rx, w.right_begin, row_len)) : 0;
    w.right_floor = b.floor;
    w.subpixel = options.subpixel;
    w.equiangular = options.subpixel_fit == SubpixelFit::Equiangular;
    w.unique_factor = 1.0 - options.uniqueness_ratio;
    w.lr_max_diff = options.lr_max_diff;
    w.best = b.best;
    w.best_cost = b.best_cost;
    w.second_cost = b.second;
    w.cost_below = b.below;
    w.cost_above = b.above;
    w.right_min = b.right_min;
    w.right_best = b.right_best;
    w.window_min = b.window_min;
    w.window_best = b.window_best;
    w.winner_valid = b.winner_valid;
    w.right_below = b.right_below;
    w.right_above = b.right_above;
    w.match_floor = b.match_floor;
    w.lr_index = b.lr_index;
    w.lr_right = b.lr_right;
    w.disparity = b.disp + static_cast<std::size_t>(y) * W;
    w.right_disparity = b.rdisp + static_cast<std::size_t>(y) * row_len;
    w.counts = &counts;
    kern.wta(w);
  };

  for (int pass = 0; pass < 2; ++pass) {
    const int dir = pass == 0 ? 1 : -1;
    reset_paths();
    for (int n = 0; n < H; ++n) {
      const int y = dir > 0 ? n : H - 1 - n;
      cost_row(y);
      detail::AggregateArgs a;
      a.width = W;
      a.dp = dp;
      a.dir = dir;
      a.accumulate = pass == 1;
      a.cost = b.cost;
      a.intensity = b.inten_l + static_cast<std::size_t>(y) * W;
      a.p1 = static_cast<u16>(options.p1);
      a.p2_table = p2_table;
      a.h_p2 = b.h_p2;
      a.stride = path_stride;
      for (int k = 0; k < row_paths; ++k) {
        const int ry = detail::kRowDy[set][k], parity = n % ry;  // row n reads row n - ry: the same parity
        a.rows[k].path = b.rows[k].path[parity] + detail::kPadPixels * path_stride;
        a.rows[k].pred_min = b.rows[k].pred_min;
        a.rows[k].pred_min_p2 = b.rows[k].pred_min_p2;
        a.rows[k].path_min = b.rows[k].path_min[parity];
        a.rows[k].ring = b.rows[k].ring;
        a.rows[k].intensity_prev = n < ry ? nullptr : b.inten_l + static_cast<std::size_t>(y - ry * dir) * W;
      }
      a.horizontal[0] = b.horizontal[0];
      a.horizontal[1] = b.horizontal[1];
      a.zero = b.zero;
      u16* big_row = b.sum + static_cast<std::size_t>(y) * W * dp;
      a.sum = pass == 0 ? big_row : b.sum_row;
      a.sum_in = pass == 0 ? nullptr : big_row;
      kern.aggregate[set][pass](a);
      if (pass == 1) finish_row(y);
    }
  }

  summary.rejected_input = counts.input;
  summary.rejected_border = counts.border;
  summary.rejected_uniqueness = counts.uniqueness;
  summary.rejected_lr = counts.lr;

  if (options.speckle_max_size > 0) {
    const short invalid = std::numeric_limits<short>::min();
    // 16 * D as lround (|16 D| < 2^15), in the SIMD unit.
    kern.disparity_fixed_point(b.disp, static_cast<std::size_t>(W) * H, invalid, b.speckle_img);
    cv::Mat img(H, W, CV_16SC1, b.speckle_img);
    const int buf_bytes = static_cast<int>(speckle_buffer_bytes(W, H));
    cv::Mat buf(1, buf_bytes, CV_8UC1, b.speckle_buf);
    cv::filterSpeckles(img, invalid, options.speckle_max_size, options.speckle_max_diff * 16.0, buf);
    TESSERA_ASSERT(buf.data == b.speckle_buf, "cv::filterSpeckles reallocated its buffer");
    for (std::size_t i = 0; i < static_cast<std::size_t>(W) * H; ++i)
      if (b.speckle_img[i] == invalid && !std::isnan(b.disp[i])) {
        b.disp[i] = std::numeric_limits<float>::quiet_NaN();
        ++summary.rejected_speckle;
      }
  }

  for (i64 y = disparity.y0(); y < disparity.rect().bottom(); ++y) {
    const float* src = b.disp + (y - left.y0()) * W + (disparity.x0() - left.x0());
    float* dst = disparity.row(y);
    std::memcpy(dst, src, sizeof(float) * static_cast<std::size_t>(disparity.width()));
    for (i64 x = 0; x < disparity.width(); ++x) summary.valid += !std::isnan(dst[x]);
  }
  if (!right_disparity.empty()) {
    for (i64 y = right_disparity.y0(); y < right_disparity.rect().bottom(); ++y) {
      float* dst = right_disparity.row(y);
      const bool in_rows = y >= left.y0() && y < left.rect().bottom();
      for (i64 x = 0; x < right_disparity.width(); ++x) {
        const i64 i = right_disparity.x0() + x - first_rx;
        dst[x] = (in_rows && i >= 0 && i < row_len) ? b.rdisp[(y - left.y0()) * row_len + i]
                                                    : std::numeric_limits<float>::quiet_NaN();
      }
    }
  }
  summary.seconds_aggregation = aggregation.seconds();
  summary.seconds_total = total.seconds();
  return summary;
}

template SgmSummary sgm_match<std::uint8_t>(View<const std::uint8_t>, View<const std::uint8_t>, View<float>,
                                            const SgmOptions&, View<float>, std::span<std::byte>);
template SgmSummary sgm_match<std::uint16_t>(View<const std::uint16_t>, View<const std::uint16_t>, View<float>,
                                             const SgmOptions&, View<float>, std::span<std::byte>);
template SgmSummary sgm_match<float>(View<const float>, View<const float>, View<float>, const SgmOptions&,
                                     View<float>, std::span<std::byte>);

}  // namespace tessera::stereo
