// AVX-512 (F, BW, VL, DQ) SGM row loops (32 disparities per register);
// bit-identical to sgm_portable.cpp. The census cost uses VPOPCNTW when the
// CPU has AVX512_BITALG and a nibble-table popcount otherwise. Compiled
// with target pragmas; selected at run time only on CPUs that have them.
// GCC 12 warns about _mm512_undefined_* and _mm256_undefined_* inside its
// own intrinsic headers (a known false positive, as -Wmaybe-uninitialized
// or, once inlined deep enough, -Wuninitialized); silence it for this unit
// only.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#include <immintrin.h>

#include <cstddef>
#include <cstdint>
#include <type_traits>

#include "sgm_simd.hpp"

#pragma GCC push_options
#pragma GCC target("avx512f,avx512bw,avx512vl,avx512dq,avx2,bmi2,popcnt")

namespace tessera::stereo::detail {
namespace avx512_isa {

#include "sgm_rows.inc"
#include "mgm_rows.inc"

struct V {
  static constexpr int N = 32;
  using reg = __m512i;
  static reg load(const u16* p) { return _mm512_loadu_si512(p); }
  static void store(u16* p, reg r) { _mm512_storeu_si512(p, r); }
  static void store_stream(u16* p, reg r) { _mm512_stream_si512(reinterpret_cast<__m512i*>(p), r); }
  static void fence() { _mm_sfence(); }
  static void prefetch(const u16* p) { _mm_prefetch(reinterpret_cast<const char*>(p), _MM_HINT_T0); }
  static reg set1(u16 x) { return _mm512_set1_epi16(static_cast<short>(x)); }
  static reg adds(reg a, reg b) { return _mm512_adds_epu16(a, b); }
  static reg subs(reg a, reg b) { return _mm512_subs_epu16(a, b); }
  static reg add(reg a, reg b) { return _mm512_add_epi16(a, b); }
  static reg sub(reg a, reg b) { return _mm512_sub_epi16(a, b); }
  static reg min(reg a, reg b) { return _mm512_min_epu16(a, b); }
  static reg max(reg a, reg b) { return _mm512_max_epu16(a, b); }
  static reg bxor(reg a, reg b) { return _mm512_xor_si512(a, b); }
  static reg avg(reg a, reg b) { return _mm512_avg_epu16(a, b); }
  // N bytes zero-extended to u16 lanes.
  static reg load_u8(const std::uint8_t* p) {
    return _mm512_cvtepu8_epi16(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(p)));
  }
  // A 256-entry u16 table in registers; lookup256 maps lanes 0..255 through
  // it: vpermt2w picks among 64 entries by index bits 0..5, bits 6 and 7
  // select among four such lookups.
  struct Table256 {
    reg t[8];
  };
  static Table256 load_table256(const u16* table) {
    Table256 t;
    for (int i = 0; i < 8; ++i) t.t[i] = load(table + 32 * i);
    return t;
  }
  static reg lookup256(const Table256& t, reg idx) {
    const reg r0 = _mm512_permutex2var_epi16(t.t[0], idx, t.t[1]);
    const reg r1 = _mm512_permutex2var_epi16(t.t[2], idx, t.t[3]);
    const reg r2 = _mm512_permutex2var_epi16(t.t[4], idx, t.t[5]);
    const reg r3 = _mm512_permutex2var_epi16(t.t[6], idx, t.t[7]);
    const __mmask32 b6 = _mm512_test_epi16_mask(idx, _mm512_set1_epi16(64));
    const __mmask32 b7 = _mm512_test_epi16_mask(idx, _mm512_set1_epi16(128));
    return _mm512_mask_mov_epi16(_mm512_mask_mov_epi16(r0, b6, r1), b7, _mm512_mask_mov_epi16(r2, b6, r3));
  }
  // Nibble-table popcount of each byte.
  static reg popcnt8(reg v) {
    const reg table = _mm512_broadcast_i32x4(_mm_setr_epi8(0, 1, 1, 2, 1, 2, 2, 3, 1, 2, 2, 3, 2, 3, 3, 4));
    const reg nibble = _mm512_set1_epi8(0x0F);
    const reg lo = _mm512_shuffle_epi8(table, _mm512_and_si512(v, nibble));
    const reg hi = _mm512_shuffle_epi8(table, _mm512_and_si512(_mm512_srli_epi16(v, 4), nibble));
    return _mm512_add_epi8(lo, hi);
  }
  static reg sum_bytes(reg v) { return _mm512_maddubs_epi16(v, _mm512_set1_epi8(1)); }
  static u16 hmin(reg a) {
    const __m256i h = _mm256_min_epu16(_mm512_castsi512_si256(a), _mm512_extracti64x4_epi64(a, 1));
    const __m128i m = _mm_min_epu16(_mm256_castsi256_si128(h), _mm256_extracti128_si256(h, 1));
    return static_cast<u16>(_mm_cvtsi128_si32(_mm_minpos_epu16(m)) & 0xFFFF);
  }
  // The keys as u32 (arg in the low half), the two halves' minima, then a tree.
  static std::uint32_t hmin_key(reg m, reg arg) {
    const reg k = _mm512_min_epu32(_mm512_unpacklo_epi16(arg, m), _mm512_unpackhi_epi16(arg, m));
    const __m256i k8 = _mm256_min_epu32(_mm512_castsi512_si256(k), _mm512_extracti64x4_epi64(k, 1));
    __m128i h = _mm_min_epu32(_mm256_castsi256_si128(k8), _mm256_extracti128_si256(k8, 1));
    h = _mm_min_epu32(h, _mm_shuffle_epi32(h, 0x4E));
    h = _mm_min_epu32(h, _mm_shuffle_epi32(h, 0xB1));
    return static_cast<std::uint32_t>(_mm_cvtsi128_si32(h));
  }
  static u16 first(reg a) { return static_cast<u16>(_mm_cvtsi128_si32(_mm512_castsi512_si128(a)) & 0xFFFF); }
  // vpermt2w: index bit 5 picks the second operand.
  static reg shift_up(reg cur, reg prev) {
    const reg idx = _mm512_set_epi16(30, 29, 28, 27, 26, 25, 24, 23, 22, 21, 20, 19, 18, 17, 16, 15, 14, 13, 12, 11,
                                     10, 9, 8, 7, 6, 5, 4, 3, 2, 1, 0, 63);
    return _mm512_permutex2var_epi16(cur, idx, prev);
  }
  static reg shift_down(reg cur, reg next) {
    const reg idx = _mm512_set_epi16(32, 31, 30, 29, 28, 27, 26, 25, 24, 23, 22, 21, 20, 19, 18, 17, 16, 15, 14, 13,
                                     12, 11, 10, 9, 8, 7, 6, 5, 4, 3, 2, 1);
    return _mm512_permutex2var_epi16(cur, idx, next);
  }
  // A row sweep's carry is the previous chunk (0xFFFF before the first).
  static reg edge_carry(reg, reg inf) { return inf; }
  static void neighbours(reg* carry, reg cur, reg next, reg* below, reg* above) {
    *below = shift_up(cur, *carry);
    *above = shift_down(cur, next);
    *carry = cur;
  }
  // Every path of a pixel in one group: 32 registers hold the chunk, carry
  // and minimum of the 4 paths of a pass of 8 (16 paths spill some).
  static constexpr int kSweepGroup = 8;
  static reg iota(u16 d0) {
    return _mm512_add_epi16(
        _mm512_set1_epi16(static_cast<short>(d0)),
        _mm512_set_epi16(31, 30, 29, 28, 27, 26, 25, 24, 23, 22, 21, 20, 19, 18, 17, 16, 15, 14, 13, 12, 11, 10, 9,
                         8, 7, 6, 5, 4, 3, 2, 1, 0));
  }
  static void lt_update(reg s, reg* min, reg* arg, u16 d0) {
    const __mmask32 lt = _mm512_cmplt_epu16_mask(s, *min);
    *min = _mm512_min_epu16(*min, s);
    *arg = _mm512_mask_mov_epi16(*arg, lt, iota(d0));
  }
  static reg select_le(reg a, reg b, reg x, reg y) { return _mm512_mask_mov_epi16(y, _mm512_cmple_epu16_mask(a, b), x); }
};

// NormalizeFn: normalize_f32_row's arithmetic on 8 doubles at a time (the
// same IEEE operations in the same order, so the same bytes); the tail goes
// through normalize_f32_row.
void normalize_f32_avx512(const float* in, int n, double lo, double scale, std::uint8_t* intensity,
                          std::uint8_t* valid) {
  const __m512d vlo = _mm512_set1_pd(lo), vscale = _mm512_set1_pd(scale);
  const __m512d half = _mm512_set1_pd(0.5), high_from = _mm512_set1_pd(254.5), huge_from = _mm512_set1_pd(0x1p63);
  const __m512d c255 = _mm512_set1_pd(255.0), zero = _mm512_setzero_pd();
  const __m256i i255 = _mm256_set1_epi32(255), izero = _mm256_setzero_si256(), ione = _mm256_set1_epi32(1);
  int x = 0;
  for (; x + 8 <= n; x += 8) {
    const __m256 v = _mm256_loadu_ps(in + x);
    const __m512d t = _mm512_mul_pd(_mm512_sub_pd(_mm512_cvtps_pd(v), vlo), vscale);
    const __mmask8 not_low = _mm512_cmp_pd_mask(t, half, _CMP_GE_OQ);  // false for NaN
    const __mmask8 high = _mm512_cmp_pd_mask(t, high_from, _CMP_GE_OQ);
    const __mmask8 huge = _mm512_cmp_pd_mask(t, huge_from, _CMP_GE_OQ);
    const __m512d c = _mm512_mask_blend_pd(not_low, zero, _mm512_mask_blend_pd(high, t, c255));
    const __m256i r = _mm512_cvttpd_epi32(c);
    const __mmask8 up = _mm512_cmp_pd_mask(_mm512_sub_pd(c, _mm512_cvtepi32_pd(r)), half, _CMP_GE_OQ);
    __m256i out = _mm256_mask_add_epi32(r, up, r, ione);
    out = _mm256_mask_blend_epi32(high, out, _mm256_mask_blend_epi32(huge, i255, izero));
    out = _mm256_mask_blend_epi32(not_low, izero, out);
    _mm_storel_epi64(reinterpret_cast<__m128i*>(intensity + x), _mm256_cvtepi32_epi8(out));
    const __mmask8 ok = _mm256_cmp_ps_mask(v, v, _CMP_ORD_Q);
    _mm_storel_epi64(reinterpret_cast<__m128i*>(valid + x), _mm_maskz_set1_epi8(ok, 1));
  }
  if (x < n) normalize_f32_row(in + x, n - x, lo, scale, intensity + x, valid + x);
}

// CensusRowFn with the bits of each plane in a register: for 32 pixels at a
// time, every offset of the plane is one compare into a mask and one
// shift-in (acc = 2 acc + bit), and each plane is stored once (the generic
// census_row reads and writes the plane once per offset). The remaining
// pixels of the row go through census_row.
template <class T>
inline __mmask32 less_than32(const T* a, const T* b) {
  if constexpr (std::is_same_v<T, std::uint8_t>) {
    return _mm256_cmplt_epu8_mask(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(a)),
                                  _mm256_loadu_si256(reinterpret_cast<const __m256i*>(b)));
  } else if constexpr (std::is_same_v<T, std::uint16_t>) {
    return _mm512_cmplt_epu16_mask(_mm512_loadu_si512(a), _mm512_loadu_si512(b));
  } else {  // ordered and quiet: false for NaN, as the scalar <
    const __mmask16 lo = _mm512_cmp_ps_mask(_mm512_loadu_ps(a), _mm512_loadu_ps(b), _CMP_LT_OQ);
    const __mmask16 hi = _mm512_cmp_ps_mask(_mm512_loadu_ps(a + 16), _mm512_loadu_ps(b + 16), _CMP_LT_OQ);
    return static_cast<__mmask32>(_mm512_kunpackw(hi, lo));
  }
}

// Lanes dx .. dx + 15 of the pair (lo, hi) of 32-bit lanes (dx <= 8; the
// switch folds away once the caller's loop over dx is unrolled).
inline __m512i lanes_from(__m512i hi, __m512i lo, int dx) {
  switch (dx) {
    case 0: return lo;
    case 1: return _mm512_alignr_epi32(hi, lo, 1);
    case 2: return _mm512_alignr_epi32(hi, lo, 2);
    case 3: return _mm512_alignr_epi32(hi, lo, 3);
    case 4: return _mm512_alignr_epi32(hi, lo, 4);
    case 5: return _mm512_alignr_epi32(hi, lo, 5);
    case 6: return _mm512_alignr_epi32(hi, lo, 6);
    case 7: return _mm512_alignr_epi32(hi, lo, 7);
    default: return _mm512_alignr_epi32(hi, lo, 8);
  }
}

template <class T, int CW>
void census_row_avx512_cw(const T* rows, std::size_t padded_width, int ch, int n, u16* const* planes) {
  constexpr int cw = CW;
  const int rw = cw / 2, rh = ch / 2, offsets = cw * ch - 1;
  const T* centre = rows + static_cast<std::size_t>(rh) * padded_width + rw;
  const __m512i one = _mm512_set1_epi16(1);
  const int blocks = n / 32 * 32;
  for (int x = 0; x < blocks; x += 32) {
    __m512i acc = _mm512_setzero_si512();
    int j = 0;
    // Float rows: the 32 + cw - 1 pixels of a window row as three vectors,
    // each offset's neighbours as lane shifts (valignd) of them rather than
    // two more unaligned loads.
    __m512 c_lo, c_hi;
    if constexpr (std::is_same_v<T, float>) {
      c_lo = _mm512_loadu_ps(centre + x);
      c_hi = _mm512_loadu_ps(centre + x + 16);
    }
    for (int dy = 0; dy < ch; ++dy) {
      const T* row = rows + static_cast<std::size_t>(dy) * padded_width + x;
      __m512i r0, r1, r2;
      if constexpr (std::is_same_v<T, float>) {
        r0 = _mm512_castps_si512(_mm512_loadu_ps(row));
        r1 = _mm512_castps_si512(_mm512_loadu_ps(row + 16));
        // Only lanes 0..7 (cw - 1 <= 8) are used, and only they exist at the
        // end of the last window row: a masked load, which does not touch
        // the others.
        r2 = _mm512_castps_si512(_mm512_maskz_loadu_ps(0x00FF, row + 32));
      }
#pragma GCC unroll 9
      for (int dx = 0; dx < cw; ++dx) {
        if (dy == rh && dx == rw) continue;
        __mmask32 lt;
        if constexpr (std::is_same_v<T, float>) {
          const __m512 lo = _mm512_castsi512_ps(lanes_from(r1, r0, dx));
          const __m512 hi = _mm512_castsi512_ps(lanes_from(r2, r1, dx));
          lt = static_cast<__mmask32>(
              _mm512_kunpackw(_mm512_cmp_ps_mask(hi, c_hi, _CMP_LT_OQ), _mm512_cmp_ps_mask(lo, c_lo, _CMP_LT_OQ)));
        } else {
          lt = less_than32(row + dx, centre + x);
        }
        acc = _mm512_add_epi16(acc, acc);
        acc = _mm512_mask_add_epi16(acc, lt, acc, one);
        ++j;
        if (j % 16 == 0 || j == offsets) {
          _mm512_storeu_si512(planes[(j - 1) / 16] + x, acc);
          acc = _mm512_setzero_si512();
        }
      }
    }
  }
  if (blocks < n) {
    u16* tail[kMaxCensusPlanes];
    for (int k = 0; k * 16 < offsets; ++k) tail[k] = planes[k] + blocks;
    census_row(rows + blocks, padded_width, cw, ch, n - blocks, tail);
  }
}

template <class T>
void census_row_avx512(const T* rows, std::size_t padded_width, int cw, int ch, int n, u16* const* planes) {
  switch (cw) {
    case 3: return census_row_avx512_cw<T, 3>(rows, padded_width, ch, n, planes);
    case 5: return census_row_avx512_cw<T, 5>(rows, padded_width, ch, n, planes);
    case 7: return census_row_avx512_cw<T, 7>(rows, padded_width, ch, n, planes);
    default: return census_row_avx512_cw<T, 9>(rows, padded_width, ch, n, planes);
  }
}

}  // namespace avx512_isa
}  // namespace tessera::stereo::detail
#pragma GCC pop_options

// The census cost with VPOPCNTW (AVX512_BITALG), in its own region so that
// no other loop of this unit can pick up those instructions. The same
// arithmetic as census_cost_row in sgm_rows.inc.
#pragma GCC push_options
#pragma GCC target("avx512f,avx512bw,avx512vl,avx512dq,avx512bitalg,avx2,bmi2,popcnt")
namespace tessera::stereo::detail::avx512_isa {
// Planes is a template argument so that the plane loop unrolls and the
// left planes stay in registers.
template <int Planes>
void census_cost_bitalg_planes(const CensusCostArgs& a) {
  const int dp = a.dp;
  const int full = a.disparities / 32 * 32;
  const __m512i cmax = _mm512_set1_epi16(static_cast<short>(a.cost_max));
  // Local copies: the stores may alias anything, a's fields included (the
  // compiler would reload every pointer for every chunk).
  const std::uint16_t* right[Planes];
  for (int k = 0; k < Planes; ++k) right[k] = a.right[k];
  const std::uint16_t* const lane_pad = a.lane_pad;
  for (int x = 0; x < a.width; ++x) {
    __m512i l[Planes];
    for (int k = 0; k < Planes; ++k) l[k] = _mm512_set1_epi16(static_cast<short>(a.left[k][x]));
    std::uint16_t* out = a.cost + static_cast<std::size_t>(x) * dp;
    const std::uint16_t* floor = a.floor + x;
    const bool valid = a.left_valid[x] != 0;
    for (int d = 0; d < dp; d += 32) {
      __m512i c = _mm512_popcnt_epi16(_mm512_xor_si512(l[0], _mm512_loadu_si512(right[0] + x + d)));
      for (int k = 1; k < Planes; ++k)
        c = _mm512_add_epi16(c, _mm512_popcnt_epi16(_mm512_xor_si512(l[k], _mm512_loadu_si512(right[k] + x + d))));
      c = _mm512_max_epu16(c, _mm512_loadu_si512(floor + d));
      if (!valid) c = cmax;
      if (d >= full) c = _mm512_max_epu16(c, _mm512_loadu_si512(lane_pad + d));
      _mm512_storeu_si512(out + d, c);
    }
  }
}

// The same with dp = Chunks * 32 known: the right planes and the floor at
// x + d are kept in registers and slide down one lane per pixel (the lane
// entering at the top is x + dp's), instead of unaligned loads, which cross
// a cache line each and cost about two aligned loads (24.8 against 28.3 ms
// for a 500² tile at D = 128, 9x7 census).
template <int Planes, int Chunks>
void census_cost_bitalg_sliding(const CensusCostArgs& a) {
  constexpr int dp = Chunks * 32;
  const int full = a.disparities / 32 * 32;
  const __m512i cmax = _mm512_set1_epi16(static_cast<short>(a.cost_max));
  const std::uint16_t* right[Planes];
  for (int k = 0; k < Planes; ++k) right[k] = a.right[k];
  const std::uint16_t* const lane_pad = a.lane_pad;
  const std::uint16_t* const floor = a.floor;
  __m512i window[Planes][Chunks], floor_window[Chunks];
  for (int c = 0; c < Chunks; ++c) {
    for (int k = 0; k < Planes; ++k) window[k][c] = _mm512_loadu_si512(right[k] + 32 * c);
    floor_window[c] = _mm512_loadu_si512(floor + 32 * c);
  }
  for (int x = 0; x < a.width; ++x) {
    __m512i l[Planes];
    for (int k = 0; k < Planes; ++k) l[k] = _mm512_set1_epi16(static_cast<short>(a.left[k][x]));
    std::uint16_t* out = a.cost + static_cast<std::size_t>(x) * dp;
    const bool valid = a.left_valid[x] != 0;
    for (int c = 0; c < Chunks; ++c) {
      __m512i cost = _mm512_popcnt_epi16(_mm512_xor_si512(l[0], window[0][c]));
      for (int k = 1; k < Planes; ++k)
        cost = _mm512_add_epi16(cost, _mm512_popcnt_epi16(_mm512_xor_si512(l[k], window[k][c])));
      cost = _mm512_max_epu16(cost, floor_window[c]);
      if (!valid) cost = cmax;
      if (32 * c >= full) cost = _mm512_max_epu16(cost, _mm512_loadu_si512(lane_pad + 32 * c));
      _mm512_storeu_si512(out + 32 * c, cost);
    }
    // Slide to x + 1 (index x + dp exists: the rows hold width + dp entries).
    const int top = x + dp;
    for (int k = 0; k < Planes; ++k) {
      for (int c = 0; c + 1 < Chunks; ++c) window[k][c] = V::shift_down(window[k][c], window[k][c + 1]);
      window[k][Chunks - 1] = V::shift_down(window[k][Chunks - 1], V::set1(right[k][top]));
    }
    for (int c = 0; c + 1 < Chunks; ++c) floor_window[c] = V::shift_down(floor_window[c], floor_window[c + 1]);
    floor_window[Chunks - 1] = V::shift_down(floor_window[Chunks - 1], V::set1(floor[top]));
  }
}

template <int Planes>
void census_cost_bitalg_dispatch(const CensusCostArgs& a) {
  switch (a.dp / 32) {
    case 1: return census_cost_bitalg_sliding<Planes, 1>(a);
    case 2: return census_cost_bitalg_sliding<Planes, 2>(a);
    case 3: return census_cost_bitalg_sliding<Planes, 3>(a);
    case 4: return census_cost_bitalg_sliding<Planes, 4>(a);
    default: return census_cost_bitalg_planes<Planes>(a);
  }
}

void census_cost_bitalg(const CensusCostArgs& a) {
  switch (a.planes) {
    case 1: return census_cost_bitalg_dispatch<1>(a);
    case 2: return census_cost_bitalg_dispatch<2>(a);
    case 3: return census_cost_bitalg_dispatch<3>(a);
    default: return census_cost_bitalg_dispatch<4>(a);
  }
}
}  // namespace tessera::stereo::detail::avx512_isa
#pragma GCC pop_options

namespace tessera::stereo::detail {
const SgmKernels& avx512_kernels() {
  using avx512_isa::V;
  static const SgmKernels k{__builtin_cpu_supports("avx512bitalg") ? &avx512_isa::census_cost_bitalg
                                                                   : &avx512_isa::census_cost_row<V>,
                            {{&avx512_isa::aggregate_row<V, 0, false>, &avx512_isa::aggregate_row<V, 0, true>},
                             {&avx512_isa::aggregate_row<V, 1, false>, &avx512_isa::aggregate_row<V, 1, true>},
                             {&avx512_isa::aggregate_row<V, 2, false>, &avx512_isa::aggregate_row<V, 2, true>}},
                            &avx512_isa::wta_row<V>,
                            &avx512_isa::census_row_avx512<std::uint8_t>,
                            &avx512_isa::census_row_avx512<std::uint16_t>,
                            &avx512_isa::census_row_avx512<float>,
                            &avx512_isa::normalize_f32_avx512,
                            &avx512_isa::disparity_fixed_point_row,
                            {&avx512_isa::mgm_row<V, false>, &avx512_isa::mgm_row<V, true>}};
  return k;
}
}  // namespace tessera::stereo::detail
