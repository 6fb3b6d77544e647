// AVX2 SGM row loops (16 disparities per register); bit-identical to
// sgm_portable.cpp. Compiled with a target pragma so that the rest of the
// library keeps the baseline instruction set; selected at run time only when
// the CPU has AVX2, BMI2 and POPCNT.
#include <immintrin.h>

#include <cstddef>
#include <cstdint>

#include "sgm_simd.hpp"

#pragma GCC push_options
#pragma GCC target("avx2,bmi2,popcnt")

namespace tessera::stereo::detail {
namespace avx2_isa {

#include "sgm_rows.inc"

struct V {
  static constexpr int N = 16;
  using reg = __m256i;
  static reg load(const u16* p) { return _mm256_loadu_si256(reinterpret_cast<const __m256i*>(p)); }
  static void store(u16* p, reg r) { _mm256_storeu_si256(reinterpret_cast<__m256i*>(p), r); }
  static void store_stream(u16* p, reg r) { _mm256_stream_si256(reinterpret_cast<__m256i*>(p), r); }
  static void fence() { _mm_sfence(); }
  static reg set1(u16 x) { return _mm256_set1_epi16(static_cast<short>(x)); }
  static reg adds(reg a, reg b) { return _mm256_adds_epu16(a, b); }
  static reg subs(reg a, reg b) { return _mm256_subs_epu16(a, b); }
  static reg min(reg a, reg b) { return _mm256_min_epu16(a, b); }
  static u16 hmin(reg a) {
    const __m128i m = _mm_min_epu16(_mm256_castsi256_si128(a), _mm256_extracti128_si256(a, 1));
    return static_cast<u16>(_mm_cvtsi128_si32(_mm_minpos_epu16(m)) & 0xFFFF);
  }
  static std::uint64_t eq_mask(reg a, reg b) {
    const unsigned bytes = static_cast<unsigned>(_mm256_movemask_epi8(_mm256_cmpeq_epi16(a, b)));
    return _pext_u32(bytes, 0x55555555u);
  }
  static reg shift_up(reg cur, reg prev) {
    return _mm256_alignr_epi8(cur, _mm256_permute2x128_si256(prev, cur, 0x21), 14);
  }
  static reg shift_down(reg cur, reg next) {
    return _mm256_alignr_epi8(_mm256_permute2x128_si256(cur, next, 0x21), cur, 2);
  }
  static void lt_blend(reg s, u16* min_out, u16* arg_out, u16 d0) {
    const reg m = load(min_out);
    const reg not_lt = _mm256_cmpeq_epi16(_mm256_subs_epu16(m, s), _mm256_setzero_si256());
    store(min_out, _mm256_min_epu16(m, s));
    const reg idx = _mm256_add_epi16(_mm256_set1_epi16(static_cast<short>(d0)),
                                     _mm256_setr_epi16(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15));
    store(arg_out, _mm256_blendv_epi8(idx, load(arg_out), not_lt));
  }
};

void census_cost(const CensusCostArgs& a) {
  for (int x = 0; x < a.width; ++x) {
    const std::uint64_t c = a.left[x];
    const std::uint64_t* r = a.right + x;
    const u16* floor = a.floor + x;
    u16* out = a.cost + static_cast<std::size_t>(x) * a.dp;
    for (int d = 0; d < a.dp; d += 4) {
      const u16 p0 = static_cast<u16>(_mm_popcnt_u64(c ^ r[d]));
      const u16 p1 = static_cast<u16>(_mm_popcnt_u64(c ^ r[d + 1]));
      const u16 p2 = static_cast<u16>(_mm_popcnt_u64(c ^ r[d + 2]));
      const u16 p3 = static_cast<u16>(_mm_popcnt_u64(c ^ r[d + 3]));
      const __m128i pc = _mm_setr_epi16(static_cast<short>(p0), static_cast<short>(p1), static_cast<short>(p2),
                                        static_cast<short>(p3), 0, 0, 0, 0);
      const __m128i fl = _mm_loadl_epi64(reinterpret_cast<const __m128i*>(floor + d));
      _mm_storel_epi64(reinterpret_cast<__m128i*>(out + d), _mm_max_epu16(pc, fl));
    }
  }
}

}  // namespace avx2_isa
}  // namespace tessera::stereo::detail

#pragma GCC pop_options

namespace tessera::stereo::detail {
const SgmKernels& avx2_kernels() {
  static const SgmKernels k{&avx2_isa::census_cost, &avx2_isa::aggregate_row<avx2_isa::V, true>,
                            &avx2_isa::aggregate_row<avx2_isa::V, false>, &avx2_isa::wta_row<avx2_isa::V>};
  return k;
}
}  // namespace tessera::stereo::detail
