// SGM driver: sgm_match() as a sequence of named steps (check the inputs
// and choose the SIMD path; carve the workspace; normalize the intensities;
// census or gradients; pass 1; pass 2 with the per-row winner-takes-all and
// checks; median and speckle filters; outputs and summary). The steps run once per view,
// per row or per output pixel; the hot loops over pixels and disparities
// live in the ISA units (sgm_rows.inc through sgm_<isa>.cpp). The steps with
// logic of their own are declared in sgm_steps.hpp and tested one by one.
#include "tessera/stereo/sgm.hpp"

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <memory>
#include <span>
#include <sstream>
#include <vector>

#include "sgm_simd.hpp"
#include "sgm_steps.hpp"
#include "tessera/core/arena.hpp"
#include "tessera/core/error.hpp"
#include "tessera/core/reduce.hpp"
#include "tessera/core/simd.hpp"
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

std::string sgm_aggregation_name(SgmAggregation a) { return a == SgmAggregation::Sgm ? "sgm" : "mgm"; }

SgmAggregation parse_sgm_aggregation(const std::string& name) {
  if (name == "sgm") return SgmAggregation::Sgm;
  if (name == "mgm") return SgmAggregation::Mgm;
  fail_input("unknown SGM aggregation '", name, "': allowed are sgm, mgm");
}

SgmOptions mgm_default_options() {
  SgmOptions o;
  o.aggregation = SgmAggregation::Mgm;
  // Swept P1 10..24 x P2 60..160 on Cones, Reindeer and Wood2 with the
  // other defaults (bad-2, holes as errors, non-occluded pixels): 12 / 80
  // had the least sum (3.96 + 5.61 + 2.22 %; SGM's defaults 4.34 + 5.67 +
  // 2.43 %).
  o.p1 = 12;
  o.p2 = 80;
  return o;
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
  if (aggregation == SgmAggregation::Mgm && paths != 8)
    fail_input("sgm option paths = ", paths, ": must be 8 with aggregation = mgm");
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
  o << (aggregation == SgmAggregation::Mgm ? "MGM " : "SGM ") << width << "x" << height << " D=" << disparities << " paths=" << paths << " simd=" << simd_path_name(simd)
    << ": valid " << valid << ", rejected border " << rejected_border << " uniqueness " << rejected_uniqueness
    << " lr " << rejected_lr << " speckle " << rejected_speckle << " input " << rejected_input << ", median filled "
    << median_filled << " removed " << median_removed << "; " << seconds_total
    << " s (" << mde << " MDE/s)";
  return o.str();
}

namespace {

// ---------------------------------------------------------------------------
// Shapes and the workspace.

// The path set of an option: index into detail::kRowDx / kRowDy.
int path_set(int paths) { return paths == 4 ? 0 : paths == 8 ? 1 : 2; }

// Census strings of up to 63 bits in 16-bit planes.
int census_planes(const SgmOptions& o) { return (o.census_width * o.census_height - 1 + 15) / 16; }

int padded(int d) { return (d + kLanes - 1) / kLanes * kLanes; }

// The sizes that every step shares, fixed by the views and the options. A
// row's index i = x + d runs over row_len = W + dp entries; it looks at the
// right pixel of global x first_rx + i.
struct Shape {
  int W = 0, H = 0;    // left view
  int Wr = 0, Hr = 0;  // right view
  int D = 0;           // disparities
  int dp = 0;          // D rounded up to kLanes: lanes per pixel in costs, S and paths
  int dmin = 0;
  int row_len = 0;
  int set = 0;         // path set
  int planes = 0;      // census planes
  bool census = false;
  u16 cost_max = 0;    // the largest matching cost
  Rect left, right;    // the views' rects
  i64 first_rx = 0;    // left.x + dmin
};

// Only for views that passed check_inputs (their sides fit in int).
Shape shape_of(const Rect& left, const Rect& right, const SgmOptions& o) {
  Shape s;
  s.W = static_cast<int>(left.width);
  s.H = static_cast<int>(left.height);
  s.Wr = static_cast<int>(right.width);
  s.Hr = static_cast<int>(right.height);
  s.D = o.disparities();
  s.dp = padded(s.D);
  s.dmin = o.dmin;
  s.row_len = s.W + s.dp;
  s.set = path_set(o.paths);
  s.planes = census_planes(o);
  s.census = o.cost == SgmCost::Census;
  s.cost_max = s.census ? static_cast<u16>(o.census_width * o.census_height - 1) : u16(63);
  s.left = left;
  s.right = right;
  s.first_rx = left.x + o.dmin;
  return s;
}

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
  detail::MgmPath mgm[detail::kMgmPaths];  // MGM aggregation: instead of rows and horizontal
  u16 *horizontal[2], *zero, *h_p2, *partial;
  u16 *best, *best_cost, *second, *below, *above, *right_min, *right_best, *window_min, *window_best;
  u8* winner_valid;
  u16 *right_below, *right_above, *match_floor;
  float *disp, *rdisp;
  u8* speckle_buf;
  short* speckle_img;
  float* median_out;
};

// u16 entries of a path row buffer: W + 2 * kPadPixels slots of dp lanes.
std::size_t path_row_size(i64 W, std::size_t path_stride) {
  return static_cast<std::size_t>(W + 2 * detail::kPadPixels) * path_stride;
}

// Every buffer of one match, taken from `arena` in a fixed order (a counting
// arena gives the bytes: sgm_scratch_bytes).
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
  if (o.aggregation == SgmAggregation::Mgm) {
    for (detail::MgmPath& m : b.mgm) {
      m.path = arena.take<u16>(path_row_size(W, path_stride)) + detail::kPadPixels * path_stride;
      m.path_min = arena.take<u16>(static_cast<std::size_t>(W));
      m.ring = arena.take<u16>(2 * path_stride);
      for (int j = 0; j < 2; ++j) {
        m.pred_min[j] = arena.take<u16>(static_cast<std::size_t>(W));
        m.pred_min_p2[j] = arena.take<u16>(static_cast<std::size_t>(W));
      }
    }
  }
  for (int k = 0; o.aggregation == SgmAggregation::Sgm && k < detail::kRowPathCount[set]; ++k) {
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
  b.partial = arena.take<u16>(stride);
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
  b.disp = arena.take<float>(n);
  b.rdisp = arena.take<float>(row * static_cast<std::size_t>(H));
  if (o.median_filter) b.median_out = arena.take<float>(detail::median_scratch_floats(W));
  if (o.speckle_max_size > 0) {
    b.speckle_img = arena.take<short>(n);
    b.speckle_buf = arena.take<u8>(detail::speckle_buffer_bytes(W, H));
  }
  return b;
}

// The buffers of one match, carved from the caller's scratch or, when the
// caller passes none, from a block of their own (uninitialised, huge pages:
// no memset or 4 KiB faults of the whole block). A scratch smaller than
// sgm_scratch_bytes() is an input error.
struct Workspace {
  PageBuffer owned;
  Buffers b{};
};

Workspace carve_workspace(std::span<std::byte> scratch, const Shape& s, const SgmOptions& o) {
  Arena counter;
  carve(counter, s.W, s.H, s.Wr, s.Hr, s.dp, o);
  const auto needed = static_cast<std::size_t>(counter.used());
  Workspace w;
  if (scratch.size() < needed) {
    if (!scratch.empty())
      fail_input("sgm_match: scratch of ", scratch.size(), " bytes is too small, sgm_scratch_bytes() says ", needed);
    w.owned = PageBuffer(counter.used());
    scratch = std::span<std::byte>(w.owned.data(), needed);
  }
  Arena arena(scratch.data(), static_cast<i64>(scratch.size()));
  w.b = carve(arena, s.W, s.H, s.Wr, s.Hr, s.dp, o);
  return w;
}

// ---------------------------------------------------------------------------
// Validation and the SIMD path.

// Options and views, checked before any pixel is touched (InputError with
// the first problem).
template <class T>
void check_inputs(View<const T> left, View<const T> right, View<float> disparity, View<float> right_disparity,
                  const SgmOptions& options) {
  options.validate();
  if (left.empty() || right.empty()) fail_input("sgm_match: empty view (left ", left.rect(), ", right ", right.rect(), ")");
  if (!left.rect().contains(disparity.rect()))
    fail_input("sgm_match: disparity rect ", disparity.rect(), " must lie inside the left view ", left.rect());
  if (!right_disparity.empty() && !right.rect().contains(right_disparity.rect()))
    fail_input("sgm_match: right disparity rect ", right_disparity.rect(), " must lie inside the right view ",
               right.rect());
  if (left.width() > (1 << 20) || left.height() > (1 << 20) || right.width() > (1 << 20))
    fail_input("sgm_match: views of ", left.rect(), " and ", right.rect(), " exceed 2^20 pixels on a side");
}

// The path that runs: Auto is the best this build has on this CPU; an
// explicit path the CPU lacks is an input error.
SimdPath choose_simd_path(const SgmOptions& options) {
  const SimdPath path = options.simd == SimdPath::Auto ? best_simd_path() : options.simd;
  if (!simd_path_supported(path))
    fail_input("sgm option simd = ", simd_path_name(path), " is not supported by this CPU");
  return path;
}

const detail::SgmKernels& kernels_for(SimdPath p) {
  switch (p) {
    case SimdPath::Avx512: return detail::avx512_kernels();
    case SimdPath::Avx2: return detail::avx2_kernels();
    default: return detail::portable_kernels();
  }
}

// ---------------------------------------------------------------------------
// Normalization, census and gradients (the inputs of the matching cost).

// The normalized intensity (0..255) of value v: lround((v - lo) * scale)
// clamped to 0..255, without the libm call. lround gives LONG_MIN (x86-64)
// for t >= 2^63, +inf and NaN, which the clamp makes 0; the SIMD units'
// normalize_f32_row gives the same.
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
// (the same formula) replaces the per-pixel arithmetic; float rows go
// through the SIMD unit's loop (the same formula, vectorized).
template <class T>
void normalize(View<const T> img, const detail::IntensityRange& range, u8* inten, u8* valid,
               detail::NormalizeFn normalize_f32) {
  const double lo = range.lo, scale = 255.0 / (range.hi - range.lo);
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

// What the matching cost of step 1 compares, for both views: the census
// planes, followed in the right view by a row of zeros (cost_row reads rows
// in place past the last one), or the horizontal gradients of the
// normalized intensities (the AD cost uses both).
template <class T>
void census_or_gradients(View<const T> left, View<const T> right, const Shape& s, const SgmOptions& o,
                         const detail::SgmKernels& kern, const Buffers& b) {
  if (s.census) {
    detail::CensusRowFn<T> row_fn;
    if constexpr (std::is_same_v<T, u8>) row_fn = kern.census_row_u8;
    else if constexpr (std::is_same_v<T, u16>) row_fn = kern.census_row_u16;
    else row_fn = kern.census_row_f32;
    census_transform(left, o.census_width, o.census_height, b.census_l, row_fn);
    census_transform(right, o.census_width, o.census_height, b.census_r, row_fn);
    for (int k = 0; k < s.planes; ++k)
      std::fill_n(b.census_r[k] + static_cast<std::size_t>(s.Wr) * s.Hr, s.row_len, u16(0));
  } else {
    gradient_x(b.inten_l, s.W, s.H, b.grad_l);
    gradient_x(b.inten_r, s.Wr, s.Hr, b.grad_r);
  }
}

// ---------------------------------------------------------------------------
// The matching cost of a row (step 1).

detail::RightSpan row_span(const Shape& s, int y) {
  return detail::right_span(s.left.y + y, s.first_rx, s.row_len, s.right);
}

// The AD+gradient cost of left row y against the right row copied into
// b.inten_row / b.grad_row (index i = x + d), raised to b.floor.
void ad_gradient_cost_row(const Shape& s, const Buffers& b, int y) {
  const int W = s.W, dp = s.dp;
  const u8* il = b.inten_l + static_cast<std::size_t>(y) * W;
  const u8* gl = b.grad_l + static_cast<std::size_t>(y) * W;
  const u8* ir = b.inten_row;
  const u8* gr = b.grad_row;
  const u16* floor = b.floor;
  u16* cost = b.cost;
  for (int x = 0; x < W; ++x) {
    u16* out = cost + static_cast<std::size_t>(x) * dp;
    for (int d = 0; d < dp; ++d) {
      const int i = x + d;
      const int di = std::abs(int(il[x]) - int(ir[i]));
      const int dg = std::abs(int(gl[x]) - int(gr[i]));
      const u16 c = static_cast<u16>(std::min(di, 31) + std::min(2 * dg, 32));
      out[d] = std::max(c, floor[i]);
    }
  }
}

// The matching cost of left row y at every padded disparity, into b.cost (W
// x dp): cost_max where the right pixel is missing or invalid and for an
// invalid left pixel, kPadCost in lanes d >= D. Leaves the row's cost floor
// (0 where index i has a valid right pixel, cost_max elsewhere) in b.floor,
// which the winner-takes-all of the row reads.
void cost_row(const Shape& s, const Buffers& b, const detail::SgmKernels& kern, const detail::RightSpan& span, int y) {
  const int i0 = span.begin, i1 = span.end, row_len = s.row_len, W = s.W, dp = s.dp, D = s.D;
  const std::size_t r0 = span.offset;
  std::fill_n(b.floor, row_len, s.cost_max);
  for (int i = i0; i < i1; ++i) b.floor[i] = b.valid_r[r0 + (i - i0)] ? u16(0) : s.cost_max;
  const u8* vl = b.valid_l + static_cast<std::size_t>(y) * W;
  if (s.census) {
    // When the row's right pixels start at index 0 (all but tiles clipped
    // on the left) the census planes are read in place: the entries from i1
    // to row_len (the next row's, or the zeros after the last row) have
    // floor = cost_max, and any Hamming distance of census strings is at
    // most cost_max, so they cost cost_max as the zeros of a copy would. An
    // empty span (begin = end = offset = 0) is read in place too: every
    // entry has floor = cost_max.
    const bool planes_in_place = i0 == 0;
    if (!planes_in_place)
      for (int k = 0; k < s.planes; ++k) {
        std::fill_n(b.plane_r[k], row_len, u16(0));
        std::copy_n(b.census_r[k] + r0, i1 - i0, b.plane_r[k] + i0);
      }
    detail::CensusCostArgs a;
    a.width = W;
    a.dp = dp;
    a.disparities = D;
    a.planes = s.planes;
    for (int k = 0; k < s.planes; ++k) {
      a.left[k] = b.census_l[k] + static_cast<std::size_t>(y) * W;
      a.right[k] = planes_in_place ? b.census_r[k] + r0 : b.plane_r[k];
    }
    a.floor = b.floor;
    a.left_valid = vl;
    a.cost_max = s.cost_max;
    a.lane_pad = b.lane_pad;
    a.cost = b.cost;
    kern.census_cost(a);
    return;
  }
  std::fill_n(b.inten_row, row_len, u8(0));
  std::fill_n(b.grad_row, row_len, u8(0));
  std::copy_n(b.inten_r + r0, i1 - i0, b.inten_row + i0);
  std::copy_n(b.grad_r + r0, i1 - i0, b.grad_row + i0);
  ad_gradient_cost_row(s, b, y);
  for (int x = 0; x < W; ++x) {
    u16* out = b.cost + static_cast<std::size_t>(x) * dp;
    if (!vl[x]) std::fill_n(out, D, s.cost_max);
    std::fill(out + D, out + dp, kPadCost);
  }
}

// ---------------------------------------------------------------------------
// The two aggregation passes (step 2) and the winner-takes-all (steps 3, 4).

// Zeroes every slot of the row-to-row path rows before a pass: the first
// rows of a pass (no predecessor row) and the pad slots beyond a row's ends
// read them as a path that starts afresh.
void reset_path_rows(const Shape& s, const Buffers& b) {
  const std::size_t path_row = path_row_size(s.W, static_cast<std::size_t>(s.dp));
  for (int k = 0; k < detail::kRowPathCount[s.set]; ++k)
    for (int parity = 0; parity < detail::kRowDy[s.set][k]; ++parity)
      std::fill_n(b.rows[k].path[parity], path_row, u16(0));
}

// The rows the passes only read: the horizontal path's predecessor at a
// row's start (dp zeros) and the census cost's lane pad (0 in lanes d < D,
// kPadCost in the padded ones).
void init_constant_rows(const Shape& s, const Buffers& b) {
  std::fill_n(b.zero, s.dp, u16(0));
  for (int d = 0; d < s.dp; ++d) b.lane_pad[d] = d < s.D ? u16(0) : kPadCost;
}

// The arguments of pass `pass` (0: top-down, S = the paths; 1: bottom-up,
// S += the paths) that stay the same for every row.
detail::AggregateArgs pass_args(int pass, const Shape& s, const Buffers& b, const SgmOptions& o,
                                const detail::P2Table& p2) {
  detail::AggregateArgs a;
  a.width = s.W;
  a.dp = s.dp;
  a.dir = pass == 0 ? 1 : -1;
  a.accumulate = pass == 1;
  a.cost = b.cost;
  a.p1 = static_cast<u16>(o.p1);
  a.p2_table = p2.p2;
  a.h_p2 = b.h_p2;
  a.stride = s.dp;
  for (int k = 0; k < detail::kRowPathCount[s.set]; ++k) {
    a.rows[k].pred_min = b.rows[k].pred_min;
    a.rows[k].pred_min_p2 = b.rows[k].pred_min_p2;
    a.rows[k].ring = b.rows[k].ring;
  }
  a.horizontal[0] = b.horizontal[0];
  a.horizontal[1] = b.horizontal[1];
  a.zero = b.zero;
  a.partial = b.partial;
  a.sum = pass == 0 ? nullptr : b.sum_row;
  return a;
}

// Points the row fields of a pass's arguments at left row y, the n-th row of
// the pass: its intensities, the path rows of its parity (a path of row
// step ry reads the row ry back, which has the same parity), the
// predecessor rows' intensities (none for the first ry rows) and its row of
// S (pass 1 writes it; pass 2 reads it and sums into the row buffer).
void set_pass_row(detail::AggregateArgs& a, int n, int y, const Shape& s, const Buffers& b) {
  const std::size_t W = static_cast<std::size_t>(s.W);
  a.intensity = b.inten_l + static_cast<std::size_t>(y) * W;
  for (int k = 0; k < detail::kRowPathCount[s.set]; ++k) {
    const int ry = detail::kRowDy[s.set][k], parity = n % ry;
    a.rows[k].path = b.rows[k].path[parity] + detail::kPadPixels * s.dp;
    a.rows[k].path_min = b.rows[k].path_min[parity];
    a.rows[k].intensity_prev = n < ry ? nullptr : b.inten_l + static_cast<std::size_t>(y - ry * a.dir) * W;
  }
  u16* s_row = b.sum + static_cast<std::size_t>(y) * W * s.dp;
  if (a.accumulate) a.sum_in = s_row;
  else a.sum = s_row;
}

// The arguments of an MGM pass that stay the same for every row (as
// pass_args), and their row fields for left row y, the n-th of the pass
// (the previous row of the pass is y - dir; none for n = 0). MGM reads no
// path row before writing it in a pass (the first row has no previous-row
// predecessor), so the rows need no reset.
detail::MgmArgs mgm_pass_args(int pass, const Shape& s, const Buffers& b, const SgmOptions& o,
                              const detail::P2Table& p2) {
  detail::MgmArgs a;
  a.width = s.W;
  a.dp = s.dp;
  a.dir = pass == 0 ? 1 : -1;
  a.accumulate = pass == 1;
  a.cost = b.cost;
  a.p1 = static_cast<u16>(o.p1);
  a.p2_table = p2.p2;
  a.h_p2 = b.h_p2;
  a.stride = s.dp;
  for (int k = 0; k < detail::kMgmPaths; ++k) a.paths[k] = b.mgm[k];
  a.zero = b.zero;
  a.sum = pass == 0 ? nullptr : b.sum_row;
  return a;
}

void set_mgm_row(detail::MgmArgs& a, int n, int y, const Shape& s, const Buffers& b) {
  const std::size_t W = static_cast<std::size_t>(s.W);
  a.intensity = b.inten_l + static_cast<std::size_t>(y) * W;
  a.intensity_prev = n == 0 ? nullptr : b.inten_l + static_cast<std::size_t>(y - a.dir) * W;
  u16* s_row = b.sum + static_cast<std::size_t>(y) * W * s.dp;
  if (a.accumulate) a.sum_in = s_row;
  else a.sum = s_row;
}

// The arguments of the per-row winner-takes-all that stay the same for every
// row; counts receives the rejections.
detail::WtaArgs wta_args(const Shape& s, const Buffers& b, const SgmOptions& o, detail::WtaCounts* counts) {
  detail::WtaArgs w;
  w.width = s.W;
  w.dp = s.dp;
  w.disparities = s.D;
  w.dmin = s.dmin;
  w.sum = b.sum_row;
  w.right_floor = b.floor;
  w.subpixel = o.subpixel;
  w.equiangular = o.subpixel_fit == SubpixelFit::Equiangular;
  w.unique_factor = 1.0 - o.uniqueness_ratio;
  w.lr_max_diff = o.lr_max_diff;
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
  w.counts = counts;
  return w;
}

// Points the row fields of the winner-takes-all at left row y: its validity,
// its span of right pixels, and its rows of b.disp and b.rdisp.
void set_wta_row(detail::WtaArgs& w, int y, const detail::RightSpan& span, const Shape& s, const Buffers& b) {
  w.left_valid = b.valid_l + static_cast<std::size_t>(y) * s.W;
  w.right_begin = span.begin;
  w.right_end = span.end;
  w.disparity = b.disp + static_cast<std::size_t>(y) * s.W;
  w.right_disparity = b.rdisp + static_cast<std::size_t>(y) * s.row_len;
}

// Pass 1: the rows top-down, each swept left to right, the costs recomputed
// per row; S = the sum of the pass's paths, stored for the whole view (the
// only W x H x dp buffer).
void first_pass(const Shape& s, const Buffers& b, const detail::SgmKernels& kern, const SgmOptions& o,
                const detail::P2Table& p2) {
  if (o.aggregation == SgmAggregation::Mgm) {
    detail::MgmArgs a = mgm_pass_args(0, s, b, o, p2);
    for (int y = 0; y < s.H; ++y) {
      cost_row(s, b, kern, row_span(s, y), y);
      set_mgm_row(a, y, y, s, b);
      kern.mgm[0](a);
    }
    return;
  }
  reset_path_rows(s, b);
  detail::AggregateArgs a = pass_args(0, s, b, o, p2);
  for (int y = 0; y < s.H; ++y) {
    cost_row(s, b, kern, row_span(s, y), y);
    set_pass_row(a, y, y, s, b);
    kern.aggregate[s.set][0](a);
  }
}

// Pass 2: the rows bottom-up, each swept right to left; each row's S is
// completed in a row buffer that stays in cache, then the ISA unit's wta_row
// runs steps 3 and 4 on it into the row's b.disp and b.rdisp: wta_costs (the
// winners of both views), left_disparities (sub-pixel fit, input, border and
// uniqueness tests), right_disparities, lr_check. They need the row's
// complete S, which exists only here, so they stay inside the pass. Returns
// the rejections.
detail::WtaCounts second_pass(const Shape& s, const Buffers& b, const detail::SgmKernels& kern, const SgmOptions& o,
                              const detail::P2Table& p2) {
  const bool mgm = o.aggregation == SgmAggregation::Mgm;
  if (!mgm) reset_path_rows(s, b);
  detail::AggregateArgs a = pass_args(1, s, b, o, p2);
  detail::MgmArgs ma = mgm_pass_args(1, s, b, o, p2);
  detail::WtaCounts counts;
  detail::WtaArgs w = wta_args(s, b, o, &counts);
  for (int n = 0; n < s.H; ++n) {
    const int y = s.H - 1 - n;
    const detail::RightSpan span = row_span(s, y);
    cost_row(s, b, kern, span, y);
    if (mgm) {
      set_mgm_row(ma, n, y, s, b);
      kern.mgm[1](ma);
    } else {
      set_pass_row(a, n, y, s, b);
      kern.aggregate[s.set][1](a);
    }
    set_wta_row(w, y, span, s, b);
    kern.wta(w);
  }
  return counts;
}

// ---------------------------------------------------------------------------
// Outputs.

// Copies the disparities of out.rect() from the left view's rows; returns how
// many are valid (not NaN).
i64 write_disparity(const float* disp, const Shape& s, View<float> out) {
  i64 valid = 0;
  for (i64 y = out.y0(); y < out.rect().bottom(); ++y) {
    const float* src = disp + (y - s.left.y) * s.W + (out.x0() - s.left.x);
    float* dst = out.row(y);
    std::memcpy(dst, src, sizeof(float) * static_cast<std::size_t>(out.width()));
    for (i64 x = 0; x < out.width(); ++x) valid += !std::isnan(dst[x]);
  }
  return valid;
}

// What the match did, without its timings: the sizes, the path that ran,
// the valid pixels of the output rect, and the rejections over the whole
// left view (a pixel counts once, under the first test it fails: input,
// border, uniqueness, left-right, speckle).
SgmSummary summarize(const Shape& s, const SgmOptions& o, SimdPath path, const detail::WtaCounts& counts,
                     i64 speckles, i64 valid) {
  SgmSummary summary;
  summary.width = s.W;
  summary.height = s.H;
  summary.disparities = s.D;
  summary.paths = o.paths;
  summary.aggregation = o.aggregation;
  summary.simd = path;
  summary.valid = valid;
  summary.rejected_input = counts.input;
  summary.rejected_border = counts.border;
  summary.rejected_uniqueness = counts.uniqueness;
  summary.rejected_lr = counts.lr;
  summary.rejected_speckle = speckles;
  return summary;
}

}  // namespace

// ---------------------------------------------------------------------------
// The steps of sgm_steps.hpp.

namespace detail {

template <class T>
IntensityRange intensity_range(View<const T> left, const SgmOptions& options) {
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
  return IntensityRange{lo, hi};
}

template IntensityRange intensity_range<std::uint8_t>(View<const std::uint8_t>, const SgmOptions&);
template IntensityRange intensity_range<std::uint16_t>(View<const std::uint16_t>, const SgmOptions&);
template IntensityRange intensity_range<float>(View<const float>, const SgmOptions&);

P2Table p2_table(const SgmOptions& options) {
  P2Table t;
  const double g = options.p2_gradient_scale;
  for (int i = 0; i < 256; ++i) {
    const double p2 = g > 0 ? options.p2 * g / (g + i) : options.p2;
    t.p2[i] = static_cast<u16>(std::max<long>(options.p1, std::lround(p2)));
  }
  return t;
}

RightSpan right_span(i64 row, i64 first_rx, int row_len, const Rect& right) {
  if (row < right.y || row >= right.bottom()) return {};
  const int begin = static_cast<int>(std::clamp<i64>(right.x - first_rx, 0, row_len));
  const int end = static_cast<int>(std::clamp<i64>(right.right() - first_rx, begin, row_len));
  if (end == begin) return {};
  return RightSpan{begin, end, static_cast<std::size_t>((row - right.y) * right.width + (first_rx + begin - right.x))};
}

std::size_t speckle_buffer_bytes(i64 width, i64 height) {
  return static_cast<std::size_t>(width * height) * (sizeof(cv::Point_<short>) + sizeof(int) + sizeof(uchar));
}

i64 remove_speckles(float* disparity, int width, int height, int max_size, double max_diff,
                    FixedPointFn to_fixed_point, short* fixed, std::uint8_t* buffer) {
  const short invalid = std::numeric_limits<short>::min();
  const std::size_t n = static_cast<std::size_t>(width) * height;
  to_fixed_point(disparity, n, invalid, fixed);
  cv::Mat img(height, width, CV_16SC1, fixed);
  cv::Mat buf(1, static_cast<int>(speckle_buffer_bytes(width, height)), CV_8UC1, buffer);
  cv::filterSpeckles(img, invalid, max_size, max_diff * 16.0, buf);
  TESSERA_ASSERT(buf.data == buffer, "cv::filterSpeckles reallocated its buffer");
  i64 removed = 0;
  for (std::size_t i = 0; i < n; ++i)
    if (fixed[i] == invalid && !std::isnan(disparity[i])) {
      disparity[i] = std::numeric_limits<float>::quiet_NaN();
      ++removed;
    }
  return removed;
}

std::size_t median_scratch_floats(i64 width) { return static_cast<std::size_t>(width) * 14 + 2; }

// Per output row: the 9 neighbours of every pixel in 9 rows of scratch
// (+inf for NaN and for neighbours outside the view), sorted element-wise
// by a sorting network of min/max steps (loops over x that vectorize), so
// that the valid values of pixel x are the first n of its 9; then the
// median of those n. The same arithmetic in any build: the result does not
// depend on the SIMD path.
// Compiled for AVX-512 and AVX2 as well (chosen by the CPU, not by
// SgmOptions::simd): min, max and the halved sum are exact, so every clone
// gives the same bits, and the baseline build took a pass of the
// aggregation's time here.
TESSERA_SIMD_CLONES_AVX512
MedianCounts median_filter_3x3(float* disparity, int width, int height, float* scratch) {
  MedianCounts counts;
  constexpr float inf = std::numeric_limits<float>::infinity();
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const std::size_t W = static_cast<std::size_t>(width);
  float* v[9];
  for (int k = 0; k < 9; ++k) v[k] = scratch + k * W;
  float* valid = scratch + 9 * W;     // valid neighbours, as float
  float* present = scratch + 10 * W;  // neighbours inside the view
  // The previous input row, kept before the row is overwritten.
  float* above = scratch + 11 * W;
  float* here = scratch + 12 * W;
  // One source row with a NaN on either side (W + 2 entries), so that the
  // gathers below are plain loads and vectorize.
  float* padded = scratch + 13 * W;
  padded[0] = padded[W + 1] = nan;
  for (int y = 0; y < height; ++y) {
    float* row = disparity + y * W;
    std::copy_n(row, W, here);
    const float* rows[3] = {y > 0 ? above : nullptr, here, y + 1 < height ? row + W : nullptr};
    std::fill_n(valid, W, 0.0f);
    // Neighbours inside the view: 3 columns (2 at either end of the row)
    // times the rows that exist.
    const float rows_present = float((rows[0] != nullptr) + 1 + (rows[2] != nullptr));
    for (std::size_t x = 0; x < W; ++x)
      present[x] = rows_present * (3.0f - float(x == 0) - float(x + 1 == W));
    for (int r = 0; r < 3; ++r) {
      if (rows[r]) std::copy_n(rows[r], W, padded + 1);
      else std::fill_n(padded + 1, W, nan);
      for (int dx = -1; dx <= 1; ++dx) {
        float* out = v[r * 3 + dx + 1];
        const float* in = padded + 1 + dx;
        for (std::size_t x = 0; x < W; ++x) {
          const float d = in[x];
          out[x] = d == d ? d : inf;
          valid[x] += d == d ? 1.0f : 0.0f;
        }
      }
    }
    // The insertion-sort network (exchanges (j - 1, j) for j = i .. 1, i =
    // 1 .. 8): 36 exchanges, sorted by construction.
    for (int i = 1; i < 9; ++i)
      for (int j = i; j > 0; --j) {
        float *a = v[j - 1], *b = v[j];
        for (std::size_t x = 0; x < W; ++x) {
          const float lo = std::min(a[x], b[x]), hi = std::max(a[x], b[x]);
          a[x] = lo;
          b[x] = hi;
        }
      }
    for (std::size_t x = 0; x < W; ++x) {
      const int n = static_cast<int>(valid[x]);
      float lo = 0, hi = 0;
      for (int k = 0; k < 9; ++k) {
        lo = k == (n - 1) / 2 ? v[k][x] : lo;
        hi = k == n / 2 ? v[k][x] : hi;
      }
      const float was = here[x];
      row[x] = 2.0f * valid[x] > present[x] ? 0.5f * (lo + hi) : nan;
      counts.filled += (was != was) & (row[x] == row[x]);
      counts.removed += (was == was) & (row[x] != row[x]);
    }
    std::swap(above, here);
  }
  return counts;
}

void write_right_disparity(const float* rows, const Rect& left, i64 first_rx, int row_len, View<float> out) {
  for (i64 y = out.y0(); y < out.rect().bottom(); ++y) {
    float* dst = out.row(y);
    const bool in_rows = y >= left.y && y < left.bottom();
    for (i64 x = 0; x < out.width(); ++x) {
      const i64 i = out.x0() + x - first_rx;
      dst[x] = (in_rows && i >= 0 && i < row_len) ? rows[(y - left.y) * row_len + i]
                                                  : std::numeric_limits<float>::quiet_NaN();
    }
  }
}

}  // namespace detail

std::int64_t sgm_scratch_bytes(i64 left_width, i64 left_height, i64 right_width, i64 right_height,
                               const SgmOptions& options) {
  options.validate();
  Arena count;
  carve(count, left_width, left_height, right_width, right_height, padded(options.disparities()), options);
  return count.used();
}

// The steps in order; each says what it does where it is defined.
template <class T>
SgmSummary sgm_match(View<const T> left, View<const T> right, View<float> disparity, const SgmOptions& options,
                     View<float> right_disparity, std::span<std::byte> scratch) {
  const Stopwatch total;
  check_inputs(left, right, disparity, right_disparity, options);
  const SimdPath path = choose_simd_path(options);
  const detail::SgmKernels& kern = kernels_for(path);
  const Shape s = shape_of(left.rect(), right.rect(), options);
  Workspace work = carve_workspace(scratch, s, options);
  const Buffers& b = work.b;

  const detail::IntensityRange range = detail::intensity_range(left, options);
  normalize(left, range, b.inten_l, b.valid_l, kern.normalize_f32);
  normalize(right, range, b.inten_r, b.valid_r, kern.normalize_f32);
  census_or_gradients(left, right, s, options, kern, b);
  const detail::P2Table p2 = detail::p2_table(options);
  const double seconds_cost = total.seconds();

  const Stopwatch aggregation;
  init_constant_rows(s, b);
  first_pass(s, b, kern, options, p2);
  const detail::WtaCounts counts = second_pass(s, b, kern, options, p2);
  const detail::MedianCounts median = options.median_filter ? detail::median_filter_3x3(b.disp, s.W, s.H, b.median_out)
                                                            : detail::MedianCounts{};
  const i64 speckles = options.speckle_max_size > 0
                           ? detail::remove_speckles(b.disp, s.W, s.H, options.speckle_max_size,
                                                     options.speckle_max_diff, kern.disparity_fixed_point,
                                                     b.speckle_img, b.speckle_buf)
                           : 0;
  const i64 valid = write_disparity(b.disp, s, disparity);
  if (!right_disparity.empty()) detail::write_right_disparity(b.rdisp, s.left, s.first_rx, s.row_len, right_disparity);

  SgmSummary summary = summarize(s, options, path, counts, speckles, valid);
  summary.median_filled = median.filled;
  summary.median_removed = median.removed;
  summary.seconds_cost = seconds_cost;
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
