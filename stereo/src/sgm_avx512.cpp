// AVX-512 (F, BW, VL) SGM row loops (32 disparities per register);
// bit-identical to sgm_portable.cpp. The census cost uses VPOPCNTQ when the
// CPU has AVX512_VPOPCNTDQ and a nibble-table popcount otherwise. Compiled
// with target pragmas; selected at run time only on CPUs that have them.
// GCC 12 warns about _mm512_undefined_* inside its own intrinsic headers
// (a known false positive); silence it for this unit only.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <immintrin.h>

#include <cstddef>
#include <cstdint>

#include "sgm_simd.hpp"

#pragma GCC push_options
#pragma GCC target("avx512f,avx512bw,avx512vl,avx512dq,avx2,bmi2,popcnt")

namespace tessera::stereo::detail {
namespace avx512_isa {

#include "sgm_rows.inc"

struct V {
  static constexpr int N = 32;
  using reg = __m512i;
  static reg load(const u16* p) { return _mm512_loadu_si512(p); }
  static void store(u16* p, reg r) { _mm512_storeu_si512(p, r); }
  static void store_stream(u16* p, reg r) { _mm512_stream_si512(reinterpret_cast<__m512i*>(p), r); }
  static void fence() { _mm_sfence(); }
  static reg set1(u16 x) { return _mm512_set1_epi16(static_cast<short>(x)); }
  static reg adds(reg a, reg b) { return _mm512_adds_epu16(a, b); }
  static reg subs(reg a, reg b) { return _mm512_subs_epu16(a, b); }
  static reg min(reg a, reg b) { return _mm512_min_epu16(a, b); }
  static u16 hmin(reg a) {
    const __m256i h = _mm256_min_epu16(_mm512_castsi512_si256(a), _mm512_extracti64x4_epi64(a, 1));
    const __m128i m = _mm_min_epu16(_mm256_castsi256_si128(h), _mm256_extracti128_si256(h, 1));
    return static_cast<u16>(_mm_cvtsi128_si32(_mm_minpos_epu16(m)) & 0xFFFF);
  }
  static std::uint64_t eq_mask(reg a, reg b) { return _mm512_cmpeq_epu16_mask(a, b); }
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
  static void lt_blend(reg s, u16* min_out, u16* arg_out, u16 d0) {
    const reg m = load(min_out);
    const __mmask32 lt = _mm512_cmplt_epu16_mask(s, m);
    _mm512_mask_storeu_epi16(min_out, lt, s);
    const reg idx = _mm512_add_epi16(
        _mm512_set1_epi16(static_cast<short>(d0)),
        _mm512_set_epi16(31, 30, 29, 28, 27, 26, 25, 24, 23, 22, 21, 20, 19, 18, 17, 16, 15, 14, 13, 12, 11, 10, 9,
                         8, 7, 6, 5, 4, 3, 2, 1, 0));
    _mm512_mask_storeu_epi16(arg_out, lt, idx);
  }
};

// Popcount of each 64-bit lane via a nibble table (AVX512BW only).
inline __m512i popcount_epi64_table(__m512i v) {
  const __m512i table = _mm512_broadcast_i32x4(_mm_setr_epi8(0, 1, 1, 2, 1, 2, 2, 3, 1, 2, 2, 3, 2, 3, 3, 4));
  const __m512i nibble = _mm512_set1_epi8(0x0F);
  const __m512i lo = _mm512_and_si512(v, nibble);
  const __m512i hi = _mm512_and_si512(_mm512_srli_epi16(v, 4), nibble);
  const __m512i counts = _mm512_add_epi8(_mm512_shuffle_epi8(table, lo), _mm512_shuffle_epi8(table, hi));
  return _mm512_sad_epu8(counts, _mm512_setzero_si512());
}

void census_cost_table(const CensusCostArgs& a) {
  for (int x = 0; x < a.width; ++x) {
    const __m512i c = _mm512_set1_epi64(static_cast<long long>(a.left[x]));
    const std::uint64_t* r = a.right + x;
    const u16* floor = a.floor + x;
    u16* out = a.cost + static_cast<std::size_t>(x) * a.dp;
    for (int d = 0; d < a.dp; d += 8) {
      const __m512i pc = popcount_epi64_table(_mm512_xor_si512(_mm512_loadu_si512(r + d), c));
      const __m128i w = _mm512_cvtepi64_epi16(pc);
      const __m128i fl = _mm_loadu_si128(reinterpret_cast<const __m128i*>(floor + d));
      _mm_storeu_si128(reinterpret_cast<__m128i*>(out + d), _mm_max_epu16(w, fl));
    }
  }
}

}  // namespace avx512_isa
}  // namespace tessera::stereo::detail
#pragma GCC pop_options

#pragma GCC push_options
#pragma GCC target("avx512f,avx512bw,avx512vl,avx512dq,avx512vpopcntdq,avx2,bmi2,popcnt")
namespace tessera::stereo::detail::avx512_isa {
void census_cost_vpopcnt(const CensusCostArgs& a) {
  for (int x = 0; x < a.width; ++x) {
    const __m512i c = _mm512_set1_epi64(static_cast<long long>(a.left[x]));
    const std::uint64_t* r = a.right + x;
    const std::uint16_t* floor = a.floor + x;
    std::uint16_t* out = a.cost + static_cast<std::size_t>(x) * a.dp;
    for (int d = 0; d < a.dp; d += 8) {
      const __m512i pc = _mm512_popcnt_epi64(_mm512_xor_si512(_mm512_loadu_si512(r + d), c));
      const __m128i w = _mm512_cvtepi64_epi16(pc);
      const __m128i fl = _mm_loadu_si128(reinterpret_cast<const __m128i*>(floor + d));
      _mm_storeu_si128(reinterpret_cast<__m128i*>(out + d), _mm_max_epu16(w, fl));
    }
  }
}
}  // namespace tessera::stereo::detail::avx512_isa
#pragma GCC pop_options

namespace tessera::stereo::detail {
const SgmKernels& avx512_kernels() {
  static const SgmKernels k{
      __builtin_cpu_supports("avx512vpopcntdq") ? &avx512_isa::census_cost_vpopcnt : &avx512_isa::census_cost_table,
      &avx512_isa::aggregate_row<avx512_isa::V, true>, &avx512_isa::aggregate_row<avx512_isa::V, false>,
      &avx512_isa::wta_row<avx512_isa::V>};
  return k;
}
}  // namespace tessera::stereo::detail
