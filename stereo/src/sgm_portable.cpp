// Portable (plain C++) SGM row loops: the reference the SIMD paths must
// match bit for bit. See sgm_simd.hpp for the layouts.
#include <bit>
#include <cstdint>

#include "sgm_simd.hpp"

namespace tessera::stereo::detail {
namespace portable_isa {

#include "sgm_rows.inc"

struct V {
  static constexpr int N = 16;
  struct reg {
    u16 v[N];
  };
  static reg load(const u16* p) {
    reg r;
    for (int i = 0; i < N; ++i) r.v[i] = p[i];
    return r;
  }
  static void store(u16* p, const reg& r) {
    for (int i = 0; i < N; ++i) p[i] = r.v[i];
  }
  static void store_stream(u16* p, const reg& r) { store(p, r); }
  static void fence() {}
  static reg set1(u16 x) {
    reg r;
    for (int i = 0; i < N; ++i) r.v[i] = x;
    return r;
  }
  static reg adds(const reg& a, const reg& b) {
    reg r;
    for (int i = 0; i < N; ++i) r.v[i] = sat_add(a.v[i], b.v[i]);
    return r;
  }
  static reg subs(const reg& a, const reg& b) {
    reg r;
    for (int i = 0; i < N; ++i) r.v[i] = a.v[i] > b.v[i] ? u16(a.v[i] - b.v[i]) : u16(0);
    return r;
  }
  static reg min(const reg& a, const reg& b) {
    reg r;
    for (int i = 0; i < N; ++i) r.v[i] = a.v[i] < b.v[i] ? a.v[i] : b.v[i];
    return r;
  }
  static u16 hmin(const reg& a) {
    u16 m = a.v[0];
    for (int i = 1; i < N; ++i) m = a.v[i] < m ? a.v[i] : m;
    return m;
  }
  static std::uint64_t eq_mask(const reg& a, const reg& b) {
    std::uint64_t m = 0;
    for (int i = 0; i < N; ++i)
      if (a.v[i] == b.v[i]) m |= std::uint64_t{1} << i;
    return m;
  }
  static reg shift_up(const reg& cur, const reg& prev) {
    reg r;
    r.v[0] = prev.v[N - 1];
    for (int i = 1; i < N; ++i) r.v[i] = cur.v[i - 1];
    return r;
  }
  static reg shift_down(const reg& cur, const reg& next) {
    reg r;
    for (int i = 0; i + 1 < N; ++i) r.v[i] = cur.v[i + 1];
    r.v[N - 1] = next.v[0];
    return r;
  }
  static void lt_blend(const reg& s, u16* min_out, u16* arg_out, u16 d0) {
    for (int i = 0; i < N; ++i) {
      if (s.v[i] < min_out[i]) {
        min_out[i] = s.v[i];
        arg_out[i] = static_cast<u16>(d0 + i);
      }
    }
  }
};

void census_cost(const CensusCostArgs& a) {
  for (int x = 0; x < a.width; ++x) {
    const std::uint64_t c = a.left[x];
    const std::uint64_t* r = a.right + x;
    const u16* floor = a.floor + x;
    u16* out = a.cost + static_cast<std::size_t>(x) * a.dp;
    for (int d = 0; d < a.dp; ++d) {
      const u16 pc = static_cast<u16>(std::popcount(c ^ r[d]));
      out[d] = pc > floor[d] ? pc : floor[d];
    }
  }
}

}  // namespace portable_isa

const SgmKernels& portable_kernels() {
  static const SgmKernels k{&portable_isa::census_cost, &portable_isa::aggregate_row<portable_isa::V, true>,
                            &portable_isa::aggregate_row<portable_isa::V, false>,
                            &portable_isa::wta_row<portable_isa::V>};
  return k;
}

}  // namespace tessera::stereo::detail
