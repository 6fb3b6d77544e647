// Portable (plain C++) SGM row loops: the reference the SIMD paths must
// match bit for bit. See sgm_simd.hpp for the layouts.
#include <cstdint>

#include "sgm_simd.hpp"

namespace tessera::stereo::detail {
namespace portable_isa {

#include "sgm_rows.inc"
#include "mgm_rows.inc"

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
  static void prefetch(const u16* p) { __builtin_prefetch(p); }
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
  static reg add(const reg& a, const reg& b) {
    reg r;
    for (int i = 0; i < N; ++i) r.v[i] = static_cast<u16>(a.v[i] + b.v[i]);
    return r;
  }
  static reg sub(const reg& a, const reg& b) {
    reg r;
    for (int i = 0; i < N; ++i) r.v[i] = static_cast<u16>(a.v[i] - b.v[i]);
    return r;
  }
  static reg min(const reg& a, const reg& b) {
    reg r;
    for (int i = 0; i < N; ++i) r.v[i] = a.v[i] < b.v[i] ? a.v[i] : b.v[i];
    return r;
  }
  static reg max(const reg& a, const reg& b) {
    reg r;
    for (int i = 0; i < N; ++i) r.v[i] = a.v[i] > b.v[i] ? a.v[i] : b.v[i];
    return r;
  }
  static reg avg(const reg& a, const reg& b) {
    reg r;
    for (int i = 0; i < N; ++i) r.v[i] = static_cast<u16>((unsigned(a.v[i]) + unsigned(b.v[i]) + 1u) >> 1);
    return r;
  }
  static reg bxor(const reg& a, const reg& b) {
    reg r;
    for (int i = 0; i < N; ++i) r.v[i] = static_cast<u16>(a.v[i] ^ b.v[i]);
    return r;
  }
  static reg load_u8(const std::uint8_t* p) {
    reg r;
    for (int i = 0; i < N; ++i) r.v[i] = p[i];
    return r;
  }
  struct Table256 {
    const u16* t;
  };
  static Table256 load_table256(const u16* table) { return Table256{table}; }
  static reg lookup256(const Table256& t, const reg& idx) {
    reg r;
    for (int i = 0; i < N; ++i) r.v[i] = t.t[idx.v[i]];
    return r;
  }
  // Bit-parallel counts in pairs, nibbles, then bytes: plain u16 arithmetic
  // that the compiler vectorizes (the baseline instruction set has no
  // POPCNT: std::popcount would call libgcc once per lane).
  static reg popcnt8(const reg& a) {
    reg r;
    for (int i = 0; i < N; ++i) {
      unsigned v = a.v[i];
      v = v - ((v >> 1) & 0x5555u);
      v = (v & 0x3333u) + ((v >> 2) & 0x3333u);
      r.v[i] = static_cast<u16>((v + (v >> 4)) & 0x0F0Fu);
    }
    return r;
  }
  static reg sum_bytes(const reg& a) {
    reg r;
    for (int i = 0; i < N; ++i) r.v[i] = static_cast<u16>((a.v[i] & 0xFF) + (a.v[i] >> 8));
    return r;
  }
  static u16 hmin(const reg& a) {
    u16 m = a.v[0];
    for (int i = 1; i < N; ++i) m = a.v[i] < m ? a.v[i] : m;
    return m;
  }
  static std::uint32_t hmin_key(const reg& m, const reg& arg) {
    std::uint32_t k = 0xFFFFFFFFu;
    for (int i = 0; i < N; ++i) {
      const std::uint32_t ki = std::uint32_t{m.v[i]} << 16 | arg.v[i];
      k = ki < k ? ki : k;
    }
    return k;
  }
  static u16 first(const reg& a) { return a.v[0]; }
  static reg iota(u16 d0) {
    reg r;
    for (int i = 0; i < N; ++i) r.v[i] = static_cast<u16>(d0 + i);
    return r;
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
  // A row sweep's carry is the previous chunk (0xFFFF before the first).
  static reg edge_carry(const reg&, const reg& inf) { return inf; }
  static void neighbours(reg* carry, const reg& cur, const reg& next, reg* below, reg* above) {
    *below = shift_up(cur, *carry);
    *above = shift_down(cur, next);
    *carry = cur;
  }
  static constexpr int kSweepGroup = 8;  // every path of a pixel at once
  static void lt_update(const reg& s, reg* min, reg* arg, u16 d0) {
    for (int i = 0; i < N; ++i) {
      if (s.v[i] < min->v[i]) {
        min->v[i] = s.v[i];
        arg->v[i] = static_cast<u16>(d0 + i);
      }
    }
  }
  static reg select_le(const reg& a, const reg& b, const reg& x, const reg& y) {
    reg r;
    for (int i = 0; i < N; ++i) r.v[i] = a.v[i] <= b.v[i] ? x.v[i] : y.v[i];
    return r;
  }
};

}  // namespace portable_isa

const SgmKernels& portable_kernels() {
  using portable_isa::V;
  static const SgmKernels k{&portable_isa::census_cost_row<V>,
                            {{&portable_isa::aggregate_row<V, 0, false>, &portable_isa::aggregate_row<V, 0, true>},
                             {&portable_isa::aggregate_row<V, 1, false>, &portable_isa::aggregate_row<V, 1, true>},
                             {&portable_isa::aggregate_row<V, 2, false>, &portable_isa::aggregate_row<V, 2, true>}},
                            &portable_isa::wta_row<V>,
                            &portable_isa::census_row<std::uint8_t>,
                            &portable_isa::census_row<std::uint16_t>,
                            &portable_isa::census_row<float>,
                            &portable_isa::normalize_f32_row,
                            &portable_isa::disparity_fixed_point_row,
                            {&portable_isa::mgm_row<V, false>, &portable_isa::mgm_row<V, true>}};
  return k;
}

}  // namespace tessera::stereo::detail
