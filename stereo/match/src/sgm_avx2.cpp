// AVX2 SGM row loops (16 disparities per register); bit-identical to
// sgm_portable.cpp (popcounts by nibble table). Compiled with a target
// pragma so that the rest of the library keeps the baseline instruction set;
// selected at run time only when the CPU has AVX2, BMI2 and POPCNT.
#include <immintrin.h>

#include <cstddef>
#include <cstdint>

#include "sgm_simd.hpp"

#pragma GCC push_options
#pragma GCC target("avx2,bmi2,popcnt")

namespace tessera::stereo::detail {
namespace avx2_isa {

#include "sgm_rows.inc"
#include "mgm_rows.inc"

struct V {
  static constexpr int N = 16;
  using reg = __m256i;
  static reg load(const u16* p) { return _mm256_loadu_si256(reinterpret_cast<const __m256i*>(p)); }
  static void store(u16* p, reg r) { _mm256_storeu_si256(reinterpret_cast<__m256i*>(p), r); }
  static void store_stream(u16* p, reg r) { _mm256_stream_si256(reinterpret_cast<__m256i*>(p), r); }
  static void fence() { _mm_sfence(); }
  static void prefetch(const u16* p) { _mm_prefetch(reinterpret_cast<const char*>(p), _MM_HINT_T0); }
  static reg set1(u16 x) { return _mm256_set1_epi16(static_cast<short>(x)); }
  static reg adds(reg a, reg b) { return _mm256_adds_epu16(a, b); }
  static reg subs(reg a, reg b) { return _mm256_subs_epu16(a, b); }
  static reg add(reg a, reg b) { return _mm256_add_epi16(a, b); }
  static reg sub(reg a, reg b) { return _mm256_sub_epi16(a, b); }
  static reg min(reg a, reg b) { return _mm256_min_epu16(a, b); }
  static reg max(reg a, reg b) { return _mm256_max_epu16(a, b); }
  static reg bxor(reg a, reg b) { return _mm256_xor_si256(a, b); }
  static reg avg(reg a, reg b) { return _mm256_avg_epu16(a, b); }
  // N bytes zero-extended to u16 lanes.
  static reg load_u8(const std::uint8_t* p) {
    return _mm256_cvtepu8_epi16(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p)));
  }
  // A 256-entry u16 table; AVX2 has no 16-bit permute across registers, so
  // lookup256 goes through memory, one lane at a time.
  struct Table256 {
    const u16* t;
  };
  static Table256 load_table256(const u16* table) { return Table256{table}; }
  static reg lookup256(const Table256& t, reg idx) {
    alignas(32) u16 i[N], r[N];
    _mm256_store_si256(reinterpret_cast<__m256i*>(i), idx);
    for (int k = 0; k < N; ++k) r[k] = t.t[i[k]];
    return _mm256_load_si256(reinterpret_cast<const __m256i*>(r));
  }
  // Nibble-table popcount of each byte.
  static reg popcnt8(reg v) {
    const reg table = _mm256_setr_epi8(0, 1, 1, 2, 1, 2, 2, 3, 1, 2, 2, 3, 2, 3, 3, 4, 0, 1, 1, 2, 1, 2, 2, 3, 1, 2,
                                       2, 3, 2, 3, 3, 4);
    const reg nibble = _mm256_set1_epi8(0x0F);
    const reg lo = _mm256_shuffle_epi8(table, _mm256_and_si256(v, nibble));
    const reg hi = _mm256_shuffle_epi8(table, _mm256_and_si256(_mm256_srli_epi16(v, 4), nibble));
    return _mm256_add_epi8(lo, hi);
  }
  static reg sum_bytes(reg v) { return _mm256_maddubs_epi16(v, _mm256_set1_epi8(1)); }
  static u16 hmin(reg a) {
    const __m128i m = _mm_min_epu16(_mm256_castsi256_si128(a), _mm256_extracti128_si256(a, 1));
    return static_cast<u16>(_mm_cvtsi128_si32(_mm_minpos_epu16(m)) & 0xFFFF);
  }
  // The keys as u32 (arg in the low half), the two halves' minima, then a tree.
  static std::uint32_t hmin_key(reg m, reg arg) {
    const reg k = _mm256_min_epu32(_mm256_unpacklo_epi16(arg, m), _mm256_unpackhi_epi16(arg, m));
    __m128i h = _mm_min_epu32(_mm256_castsi256_si128(k), _mm256_extracti128_si256(k, 1));
    h = _mm_min_epu32(h, _mm_shuffle_epi32(h, 0x4E));
    h = _mm_min_epu32(h, _mm_shuffle_epi32(h, 0xB1));
    return static_cast<std::uint32_t>(_mm_cvtsi128_si32(h));
  }
  static u16 first(reg a) { return static_cast<u16>(_mm_cvtsi128_si32(_mm256_castsi256_si128(a)) & 0xFFFF); }
  static reg shift_down(reg cur, reg next) {
    return _mm256_alignr_epi8(_mm256_permute2x128_si256(cur, next, 0x21), cur, 2);
  }
  // A row sweep's carry is [the previous chunk's high half | this chunk's
  // low half]: the cross-lane input of both shifts, so one vperm2i128 per
  // chunk serves its d + 1 neighbours and the next chunk's d - 1 ones
  // (vpalignr shifts within 128-bit halves only).
  static reg edge_carry(reg cur, reg inf) { return _mm256_permute2x128_si256(inf, cur, 0x21); }
  static void neighbours(reg* carry, reg cur, reg next, reg* below, reg* above) {
    const reg mid = _mm256_permute2x128_si256(cur, next, 0x21);
    *below = _mm256_alignr_epi8(cur, *carry, 14);
    *above = _mm256_alignr_epi8(mid, cur, 2);
    *carry = mid;
  }
  // Two paths per group: their chunks, carries and minima with the cost,
  // the sum and the temporaries fit 16 ymm registers; the 4 paths of a pass
  // of 8 at once spilled the loop-carried ones to the stack every chunk.
  static constexpr int kSweepGroup = 2;
  static reg iota(u16 d0) {
    return _mm256_add_epi16(_mm256_set1_epi16(static_cast<short>(d0)),
                            _mm256_setr_epi16(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15));
  }
  static void lt_update(reg s, reg* min, reg* arg, u16 d0) {
    const reg not_lt = _mm256_cmpeq_epi16(_mm256_subs_epu16(*min, s), _mm256_setzero_si256());
    *min = _mm256_min_epu16(*min, s);
    *arg = _mm256_blendv_epi8(iota(d0), *arg, not_lt);
  }
  // a <= b as u16: min(a, b) == a.
  static reg select_le(reg a, reg b, reg x, reg y) {
    return _mm256_blendv_epi8(y, x, _mm256_cmpeq_epi16(_mm256_min_epu16(a, b), a));
  }
};

// CensusRowFn with the bits of each plane in a register: for 16 pixels at a
// time, every offset of the plane is one compare (all ones where neighbour
// < centre) and one shift-in (acc = 2 acc - mask), and each plane is stored
// once (the generic census_row reads and writes the plane once per offset).
// u8 and u16 compare as signed 16-bit lanes (u8 zero-extended; u16 with the
// sign bit flipped); floats compare ordered and quiet (false for NaN, as the
// scalar <), 8 per register, and pack to 16-bit lanes in the order
// 0-3, 8-11, 4-7, 12-15, which the store puts back. The remaining pixels of
// the row go through census_row.
template <class T>
struct CensusLanes;
template <>
struct CensusLanes<std::uint8_t> {
  __m256i c;
  explicit CensusLanes(const std::uint8_t* centre)
      : c(_mm256_cvtepu8_epi16(_mm_loadu_si128(reinterpret_cast<const __m128i*>(centre)))) {}
  __m256i less(const std::uint8_t* p) const {
    return _mm256_cmpgt_epi16(c, _mm256_cvtepu8_epi16(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p))));
  }
  static __m256i ordered(__m256i acc) { return acc; }
};
template <>
struct CensusLanes<std::uint16_t> {
  __m256i c;
  explicit CensusLanes(const std::uint16_t* centre) : c(flip(centre)) {}
  static __m256i flip(const std::uint16_t* p) {
    return _mm256_xor_si256(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(p)), _mm256_set1_epi16(-0x8000));
  }
  __m256i less(const std::uint16_t* p) const { return _mm256_cmpgt_epi16(c, flip(p)); }
  static __m256i ordered(__m256i acc) { return acc; }
};
template <>
struct CensusLanes<float> {
  __m256 lo, hi;
  explicit CensusLanes(const float* centre) : lo(_mm256_loadu_ps(centre)), hi(_mm256_loadu_ps(centre + 8)) {}
  __m256i less(const float* p) const {
    const __m256 a = _mm256_cmp_ps(_mm256_loadu_ps(p), lo, _CMP_LT_OQ);
    const __m256 b = _mm256_cmp_ps(_mm256_loadu_ps(p + 8), hi, _CMP_LT_OQ);
    return _mm256_packs_epi32(_mm256_castps_si256(a), _mm256_castps_si256(b));
  }
  static __m256i ordered(__m256i acc) { return _mm256_permute4x64_epi64(acc, 0xD8); }
};

template <class T, int CW>
void census_row_avx2_cw(const T* rows, std::size_t padded_width, int ch, int n, u16* const* planes) {
  constexpr int cw = CW;
  const int rw = cw / 2, rh = ch / 2, offsets = cw * ch - 1;
  const T* centre = rows + static_cast<std::size_t>(rh) * padded_width + rw;
  const int blocks = n / 16 * 16;
  for (int x = 0; x < blocks; x += 16) {
    const CensusLanes<T> lanes(centre + x);
    __m256i acc = _mm256_setzero_si256();
    int j = 0;
    for (int dy = 0; dy < ch; ++dy) {
      const T* row = rows + static_cast<std::size_t>(dy) * padded_width + x;
#pragma GCC unroll 9
      for (int dx = 0; dx < cw; ++dx) {
        if (dy == rh && dx == rw) continue;
        acc = _mm256_sub_epi16(_mm256_add_epi16(acc, acc), lanes.less(row + dx));
        ++j;
        if (j % 16 == 0 || j == offsets) {
          _mm256_storeu_si256(reinterpret_cast<__m256i*>(planes[(j - 1) / 16] + x), CensusLanes<T>::ordered(acc));
          acc = _mm256_setzero_si256();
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
void census_row_avx2(const T* rows, std::size_t padded_width, int cw, int ch, int n, u16* const* planes) {
  switch (cw) {
    case 3: return census_row_avx2_cw<T, 3>(rows, padded_width, ch, n, planes);
    case 5: return census_row_avx2_cw<T, 5>(rows, padded_width, ch, n, planes);
    case 7: return census_row_avx2_cw<T, 7>(rows, padded_width, ch, n, planes);
    default: return census_row_avx2_cw<T, 9>(rows, padded_width, ch, n, planes);
  }
}

}  // namespace avx2_isa
}  // namespace tessera::stereo::detail

#pragma GCC pop_options

namespace tessera::stereo::detail {
const SgmKernels& avx2_kernels() {
  using avx2_isa::V;
  static const SgmKernels k{&avx2_isa::census_cost_row<V>,
                            {{&avx2_isa::aggregate_row<V, 0, false>, &avx2_isa::aggregate_row<V, 0, true>},
                             {&avx2_isa::aggregate_row<V, 1, false>, &avx2_isa::aggregate_row<V, 1, true>},
                             {&avx2_isa::aggregate_row<V, 2, false>, &avx2_isa::aggregate_row<V, 2, true>}},
                            &avx2_isa::wta_row<V>,
                            &avx2_isa::census_row_avx2<std::uint8_t>,
                            &avx2_isa::census_row_avx2<std::uint16_t>,
                            &avx2_isa::census_row_avx2<float>,
                            &avx2_isa::normalize_f32_row,
                            &avx2_isa::disparity_fixed_point_row,
                            {&avx2_isa::mgm_row<V, false>, &avx2_isa::mgm_row<V, true>}};
  return k;
}
}  // namespace tessera::stereo::detail
