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
  // Nibble-table popcount of each byte, then the two bytes of each lane.
  static reg popcnt16(reg v) {
    const reg table = _mm256_setr_epi8(0, 1, 1, 2, 1, 2, 2, 3, 1, 2, 2, 3, 2, 3, 3, 4, 0, 1, 1, 2, 1, 2, 2, 3, 1, 2,
                                       2, 3, 2, 3, 3, 4);
    const reg nibble = _mm256_set1_epi8(0x0F);
    const reg lo = _mm256_shuffle_epi8(table, _mm256_and_si256(v, nibble));
    const reg hi = _mm256_shuffle_epi8(table, _mm256_and_si256(_mm256_srli_epi16(v, 4), nibble));
    return _mm256_maddubs_epi16(_mm256_add_epi8(lo, hi), _mm256_set1_epi8(1));
  }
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
  static reg shift_up(reg cur, reg prev) {
    return _mm256_alignr_epi8(cur, _mm256_permute2x128_si256(prev, cur, 0x21), 14);
  }
  static reg shift_down(reg cur, reg next) {
    return _mm256_alignr_epi8(_mm256_permute2x128_si256(cur, next, 0x21), cur, 2);
  }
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
                            &avx2_isa::census_row<std::uint8_t>,
                            &avx2_isa::census_row<std::uint16_t>,
                            &avx2_isa::census_row<float>,
                            &avx2_isa::normalize_f32_row,
                            &avx2_isa::disparity_fixed_point_row,
                            {&avx2_isa::mgm_row<V, false>, &avx2_isa::mgm_row<V, true>}};
  return k;
}
}  // namespace tessera::stereo::detail
