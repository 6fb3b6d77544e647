// The SGM row loops, written once over a vector type V and included by each
// instruction-set translation unit (sgm_portable.cpp, sgm_avx2.cpp,
// sgm_avx512.cpp) inside its own namespace and target pragma. Everything
// here has internal linkage and uses no standard-library templates, so no
// code compiled for a wider instruction set can leak into other units.
//
// V provides: reg, N (lanes of u16), load/store (unaligned), set1, adds,
// subs (saturating u16), min, hmin, eq_mask (bit i set where lane i equal),
// lt_blend (where a < b: take a into *min and d into *arg), shift_up(cur,
// prev) (lane i = cur[i - 1], lane 0 = prev[N - 1]) and shift_down(cur, next)
// (lane i = cur[i + 1], lane N - 1 = next[0]), store_stream (a store that
// bypasses the caches, 64-byte aligned) and fence (orders those stores).

namespace {

using u16 = std::uint16_t;

// One path update for a chunk of disparities: prev holds the predecessor's
// costs at these disparities, below / above the same shifted by one lane
// (d - 1, d + 1), taken from registers rather than reloaded from memory
// (unaligned reloads of a just-stored vector stall store forwarding).
template <class V>
inline typename V::reg path_step(typename V::reg cost, typename V::reg prev, typename V::reg below,
                                 typename V::reg above, typename V::reg p1, typename V::reg prev_min,
                                 typename V::reg prev_min_p2) {
  typename V::reg t = V::min(prev, V::adds(below, p1));
  t = V::min(t, V::adds(above, p1));
  t = V::min(t, prev_min_p2);
  return V::subs(V::adds(cost, t), prev_min);
}

inline u16 abs_diff(std::uint8_t a, std::uint8_t b) { return a > b ? u16(a - b) : u16(b - a); }
inline u16 sat_add(u16 a, u16 b) {
  const unsigned s = unsigned(a) + unsigned(b);
  return s > 0xFFFFu ? u16(0xFFFF) : u16(s);
}

// One row of one pass: for each pixel in pass order, the horizontal path and
// the row-to-row paths (all three with Diagonals, else the vertical only),
// summed into (or added to) the row of S. The row-to-row path buffers are
// updated in place (one row each, so they stay in L2): the vertical path
// reads pixel x before it overwrites it; the path from x + dir reads a
// pixel not yet overwritten; the path from x - dir needs the old value of
// pixel x - dir, which is saved into a small ping-pong buffer just before it
// is overwritten.
template <class V, bool Diagonals>
void aggregate_row(const AggregateArgs& a) {
  using reg = typename V::reg;
  const int width = a.width, dp = a.dp;
  const int dir = a.dir;
  const reg p1 = V::set1(a.p1);
  const reg inf = V::set1(0xFFFF);
  constexpr int first_k = Diagonals ? 0 : 1;
  constexpr int last_k = Diagonals ? 2 : 1;
  const u16* zero = a.zero;
  const bool first_row = a.intensity_prev == nullptr;
  int hsel = 0, dsel = 0;
  u16 hmin_prev = 0, dmin_saved = 0;
  int x = dir > 0 ? 0 : width - 1;
  for (int n = 0; n < width; ++n, x += dir) {
    const u16* cost = a.cost + static_cast<std::size_t>(x) * dp;
    u16* sum = a.sum + static_cast<std::size_t>(x) * dp;
    const u16* sum_in = a.accumulate ? a.sum_in + static_cast<std::size_t>(x) * dp : nullptr;
    const std::uint8_t ix = a.intensity[x];

    const u16* hprev = zero;
    u16 hmin = 0, hp2 = a.p2_table[0];
    if (n > 0) {
      hprev = a.horizontal[hsel];
      hmin = hmin_prev;
      hp2 = a.p2_table[abs_diff(ix, a.intensity[x - dir])];
    }
    u16* hcur = a.horizontal[hsel ^ 1];

    // Predecessors of the row-to-row paths and where their new costs go.
    const u16* vprev[3] = {zero, zero, zero};
    u16 vmin[3] = {0, 0, 0};
    u16 vp2[3] = {a.p2_table[0], a.p2_table[0], a.p2_table[0]};
    u16* vcur[3] = {nullptr, nullptr, nullptr};
    for (int k = first_k; k <= last_k; ++k) {
      vcur[k] = a.path[k] + static_cast<std::size_t>(x) * dp;
      const int px = x + (k - 1) * dir;  // k = 0: x - dir, 1: x, 2: x + dir
      if (!first_row && px >= 0 && px < width) {
        vprev[k] = k == 0 ? a.diag_saved[dsel] : a.path[k] + static_cast<std::size_t>(px) * dp;
        vmin[k] = k == 0 ? dmin_saved : a.path_min[k][px];
        vp2[k] = a.p2_table[abs_diff(ix, a.intensity_prev[px])];
      }
    }
    u16* save = Diagonals ? a.diag_saved[dsel ^ 1] : nullptr;
    if (Diagonals) dmin_saved = a.path_min[0][x];

    const reg h_min = V::set1(hmin), h_min_p2 = V::set1(sat_add(hmin, hp2));
    reg v_min[3], v_min_p2[3];
    for (int k = first_k; k <= last_k; ++k) {
      v_min[k] = V::set1(vmin[k]);
      v_min_p2[k] = V::set1(sat_add(vmin[k], vp2[k]));
    }
    reg h_acc = inf;
    reg v_acc[3] = {inf, inf, inf};
    // Per path: the previous, current and next chunk of the predecessor.
    reg h_last = inf, h_cur = V::load(hprev);
    reg v_last[3] = {inf, inf, inf}, v_cur[3] = {inf, inf, inf};
    for (int k = first_k; k <= last_k; ++k) v_cur[k] = V::load(vprev[k]);

    for (int d = 0; d < dp; d += V::N) {
      const bool more = d + V::N < dp;
      const reg c = V::load(cost + d);
      const reg h_next = more ? V::load(hprev + d + V::N) : inf;
      reg l = path_step<V>(c, h_cur, V::shift_up(h_cur, h_last), V::shift_down(h_cur, h_next), p1, h_min,
                           h_min_p2);
      h_last = h_cur;
      h_cur = h_next;
      V::store(hcur + d, l);
      h_acc = V::min(h_acc, l);
      reg s = l;
      for (int k = first_k; k <= last_k; ++k) {
        const reg v_next = more ? V::load(vprev[k] + d + V::N) : inf;
        l = path_step<V>(c, v_cur[k], V::shift_up(v_cur[k], v_last[k]), V::shift_down(v_cur[k], v_next), p1,
                         v_min[k], v_min_p2[k]);
        v_last[k] = v_cur[k];
        v_cur[k] = v_next;
        if (k == 0) V::store(save + d, V::load(vcur[0] + d));  // the old value, for pixel x + dir
        V::store(vcur[k] + d, l);
        v_acc[k] = V::min(v_acc[k], l);
        s = V::adds(s, l);
      }
      if (a.accumulate) {
        V::store(sum + d, V::adds(s, V::load(sum_in + d)));
      } else {
        V::store_stream(sum + d, s);  // S of pass 1 is read again only a pass later
      }
    }
    hmin_prev = V::hmin(h_acc);
    for (int k = first_k; k <= last_k; ++k) a.path_min[k][x] = V::hmin(v_acc[k]);
    hsel ^= 1;
    dsel ^= 1;
  }
  if (!a.accumulate) V::fence();
}

template <class V>
void wta_row(const WtaArgs& a) {
  using reg = typename V::reg;
  const int width = a.width, dp = a.dp;
  for (int x = 0; x < width; ++x) {
    u16* s = a.sum + static_cast<std::size_t>(x) * dp;
    // Right view: S(x, d) is a candidate of the right pixel i = x + d.
    for (int d = 0; d < dp; d += V::N) {
      V::lt_blend(V::load(s + d), a.right_min + x + d, a.right_best + x + d, static_cast<u16>(d));
    }
    reg m = V::set1(0xFFFF);
    for (int d = 0; d < dp; d += V::N) m = V::min(m, V::load(s + d));
    const u16 best_cost = V::hmin(m);
    int best = 0;
    const reg bc = V::set1(best_cost);
    for (int d = 0; d < dp; d += V::N) {
      const std::uint64_t mask = V::eq_mask(V::load(s + d), bc);
      if (mask != 0) {
        best = d + __builtin_ctzll(mask);
        break;
      }
    }
    // The best cost outside best-1..best+1: mask those lanes, then restore.
    const u16 below = best > 0 ? s[best - 1] : u16(0xFFFF);
    const u16 above = best + 1 < dp ? s[best + 1] : u16(0xFFFF);
    const u16 at = s[best];
    if (best > 0) s[best - 1] = 0xFFFF;
    s[best] = 0xFFFF;
    if (best + 1 < dp) s[best + 1] = 0xFFFF;
    m = V::set1(0xFFFF);
    for (int d = 0; d < dp; d += V::N) m = V::min(m, V::load(s + d));
    if (best > 0) s[best - 1] = below;
    s[best] = at;
    if (best + 1 < dp) s[best + 1] = above;
    a.best[x] = static_cast<u16>(best);
    a.best_cost[x] = best_cost;
    a.second_cost[x] = V::hmin(m);
    a.cost_below[x] = below;
    a.cost_above[x] = above;
  }
}

}  // namespace
