// The SGM row loops, written once over a vector type V and included by each
// instruction-set translation unit (sgm_portable.cpp, sgm_avx2.cpp,
// sgm_avx512.cpp) inside its own namespace and target pragma. Everything
// here has internal linkage and uses no standard-library templates, so no
// code compiled for a wider instruction set can leak into other units.
//
// V provides: reg, N (lanes of u16), load/store (unaligned), set1, adds,
// subs (saturating u16), min, max, bxor, hmin, first (lane 0), eq_mask (bit
// i set where lane i equal), popcnt16 (per lane; not used by units that
// write their own census cost), shift_down(cur, next)
// (lane i = cur[i + 1], lane N - 1 = next[0]), shift_up(cur, prev) (lane i =
// cur[i - 1], lane 0 = prev[N - 1]), lt_update(s, &min, &arg, d0) (where s <
// min: min = s, arg = d0 + lane), exclude_near(s, d0, b) (lanes with
// d0 + lane - b in 0..2, as u16, set to 0xFFFF), store_stream (a store that
// may bypass the caches, 64-byte aligned), fence (orders those stores),
// prefetch (a hint; no effect on results), load_u8 (N bytes zero-extended
// to lanes) and a 256-entry u16 table lookup per lane (Table256,
// load_table256, lookup256).

namespace {

using u16 = std::uint16_t;

// One path update for a chunk of disparities: prev holds the predecessor's
// costs at these disparities, below / above the same shifted by one lane
// (d - 1, d + 1), taken from registers rather than reloaded from memory
// (unaligned reloads of a just-stored vector stall store forwarding).
// L = C + min(prev, min(below, above) + P1, min_prev + P2) - min_prev; the
// saturating add is monotone, so min(b, a) + P1 = min(b + P1, a + P1).
template <class V>
inline typename V::reg path_step(typename V::reg cost, typename V::reg prev, typename V::reg below,
                                 typename V::reg above, typename V::reg p1, typename V::reg prev_min,
                                 typename V::reg prev_min_p2) {
  typename V::reg t = V::adds(V::min(below, above), p1);
  t = V::min(t, prev);
  t = V::min(t, prev_min_p2);
  return V::subs(V::adds(cost, t), prev_min);
}

// Branch-free (intensity differences are random: a branch would mispredict
// half the time).
inline int abs_diff(std::uint8_t a, std::uint8_t b) {
  const int d = int(a) - int(b);
  return d < 0 ? -d : d;
}
inline u16 sat_add(u16 a, u16 b) {
  const unsigned s = unsigned(a) + unsigned(b);
  return static_cast<u16>(s < 0xFFFFu ? s : 0xFFFFu);
}

// One window offset of the census transform over n pixels: shifts the bit
// "neighbour darker than the centre" into each pixel's plane. A plain loop
// that the compiler vectorizes for this unit's instruction set.
template <class T>
void census_bits_row(u16* bits, const T* neighbour, const T* centre, int n) {
  for (int x = 0; x < n; ++x) bits[x] = static_cast<u16>((bits[x] << 1) | u16(neighbour[x] < centre[x]));
}

// Census cost of one row: the Hamming distance of the left and right census
// strings, plane by plane, raised to the floor of the right pixel, to
// cost_max for an invalid left pixel and to kPadCost in the padded lanes.
// Planes is a template argument so that the plane loop unrolls and the left
// planes stay in registers.
template <class V, int Planes>
void census_cost_row_planes(const CensusCostArgs& a) {
  using reg = typename V::reg;
  const int dp = a.dp;
  const int full = a.disparities / V::N * V::N;  // chunks below hold real lanes only
  const reg cmax = V::set1(a.cost_max);
  for (int x = 0; x < a.width; ++x) {
    reg l[Planes];
    for (int k = 0; k < Planes; ++k) l[k] = V::set1(a.left[k][x]);
    u16* out = a.cost + static_cast<std::size_t>(x) * dp;
    const u16* floor = a.floor + x;
    const bool valid = a.left_valid[x] != 0;
    for (int d = 0; d < dp; d += V::N) {
      reg c = V::popcnt16(V::bxor(l[0], V::load(a.right[0] + x + d)));
      for (int k = 1; k < Planes; ++k) c = V::adds(c, V::popcnt16(V::bxor(l[k], V::load(a.right[k] + x + d))));
      c = V::max(c, V::load(floor + d));
      if (!valid) c = cmax;
      if (d >= full) c = V::max(c, V::load(a.lane_pad + d));  // kPadCost in lanes d >= D
      V::store(out + d, c);
    }
  }
}

template <class V>
void census_cost_row(const CensusCostArgs& a) {
  switch (a.planes) {
    case 1: return census_cost_row_planes<V, 1>(a);
    case 2: return census_cost_row_planes<V, 2>(a);
    case 3: return census_cost_row_planes<V, 3>(a);
    default: return census_cost_row_planes<V, 4>(a);
  }
}

// Per-pixel inputs of one row's sweep, gathered before it starts so that the
// sweep itself does no table lookups, bounds checks or ring bookkeeping of
// minima: the P2 of the horizontal path, and for each row-to-row path the
// minimum over d of its predecessor's costs and that minimum + P2 (0 and
// P2(0) where the predecessor does not exist, i.e. the path starts afresh).
// Runs before the sweep overwrites path_min with this row's minima.
// p2[x] = P2(|in[x] - prev_in[x]|) and, with prev_min, out_min[x] =
// prev_min[x], out_min_p2[x] = prev_min[x] + p2 (saturated) for lo <= x < hi;
// vectors of N pixels, then a scalar tail.
template <class V>
void prepare_span(int lo, int hi, const std::uint8_t* in, const std::uint8_t* prev_in, const u16* prev_min,
                  const u16* table, const typename V::Table256& vtable, u16* out_min, u16* out_min_p2) {
  using reg = typename V::reg;
  int x = lo;
  for (; x + V::N <= hi; x += V::N) {
    const reg a = V::load_u8(in + x), b = V::load_u8(prev_in + x);
    const reg p2 = V::lookup256(vtable, V::subs(V::max(a, b), V::min(a, b)));
    if (prev_min) {
      const reg m = V::load(prev_min + x);
      V::store(out_min + x, m);
      V::store(out_min_p2 + x, V::adds(m, p2));
    } else {
      V::store(out_min_p2 + x, p2);
    }
  }
  for (; x < hi; ++x) {
    const u16 p2 = table[abs_diff(in[x], prev_in[x])];
    if (prev_min) {
      out_min[x] = prev_min[x];
      out_min_p2[x] = sat_add(prev_min[x], p2);
    } else {
      out_min_p2[x] = p2;
    }
  }
}

template <class V, int Set>
void prepare_row(const AggregateArgs& a) {
  constexpr int K = kRowPathCount[Set];
  const int width = a.width, dir = a.dir;
  const u16 p2_zero = a.p2_table[0];
  const typename V::Table256 vtable = V::load_table256(a.p2_table);
  const std::uint8_t* in = a.intensity;
  // Horizontal path: the predecessor of x is x - dir.
  if (width > 0) a.h_p2[dir > 0 ? 0 : width - 1] = p2_zero;
  prepare_span<V>(dir > 0 ? 1 : 0, dir > 0 ? width : width - 1, in, in - dir, nullptr, a.p2_table, vtable, nullptr,
                  a.h_p2);
  for (int k = 0; k < K; ++k) {
    const RowPath& r = a.rows[k];
    const int shift = kRowDx[Set][k] * dir;  // the predecessor of x is x - shift
    // Pixels lo <= x < hi have a predecessor.
    const int lo = r.intensity_prev ? (shift > 0 ? shift : 0) : width;
    const int hi = r.intensity_prev ? (shift < 0 ? width + shift : width) : width;
    for (int x = 0; x < lo; ++x) {
      r.pred_min[x] = 0;
      r.pred_min_p2[x] = p2_zero;
    }
    if (lo < hi)
      prepare_span<V>(lo, hi, in, r.intensity_prev - shift, r.path_min - shift, a.p2_table, vtable, r.pred_min,
                      r.pred_min_p2);
    for (int x = lo > hi ? lo : hi; x < width; ++x) {
      r.pred_min[x] = 0;
      r.pred_min_p2[x] = p2_zero;
    }
  }
}

// One row of one pass: for each pixel in pass order, the horizontal path and
// the row-to-row paths of path set `Set`, summed into (Accumulate: added to)
// the row of S. The row-to-row path buffers are updated in place (one row
// each, so they stay in L2): a path whose predecessor lies at x or ahead of
// the sweep (dx <= 0) reads it before it is overwritten, from the pad slots
// of zeros beyond the row's ends when it lies outside; a path whose
// predecessor lies behind (dx > 0) reads the old value from a small ring
// filled just before each pixel is overwritten (its slots 1..dx start as
// zeros: the first dx pixels have no predecessor). The horizontal path's
// predecessor was stored a moment ago, so its d +- 1 neighbours are lane
// shifts in registers (an unaligned reload would stall store forwarding);
// the row-to-row paths read theirs as unaligned loads (padded buffers).
template <class V, int Set, bool Accumulate>
void aggregate_row(const AggregateArgs& a) {
  using reg = typename V::reg;
  constexpr int K = kRowPathCount[Set];
  const int width = a.width, dp = a.dp, stride = a.stride;
  const int dir = a.dir;
  const reg p1 = V::set1(a.p1);
  const reg inf = V::set1(0xFFFF);
  const reg zeros = V::set1(0);
  const u16* zero = a.zero;
  prepare_row<V, Set>(a);
  // Ring slots: pixel n of the sweep saves into slot n mod (dx + 1) and
  // reads its predecessor's old value from slot (n + 1) mod (dx + 1).
  int save_slot[K];
  std::ptrdiff_t pred_offset[K];  // dx <= 0: predecessor - current, in u16
  for (int k = 0; k < K; ++k) {
    const int dx = kRowDx[Set][k];
    save_slot[k] = 0;
    pred_offset[k] = -static_cast<std::ptrdiff_t>(dx) * dir * stride;
    if (dx > 0)
      for (int s = 1; s <= dx; ++s)
        for (int d = 0; d < dp; d += V::N) V::store(a.rows[k].ring + static_cast<std::size_t>(s) * stride + d, zeros);
  }
  int hsel = 0;
  u16 hmin_prev = 0;
  // Prefetch distance for S in the second pass (pixels): S comes from
  // memory, in descending addresses over the whole pass.
  constexpr int kAhead = 6;
  int x = dir > 0 ? 0 : width - 1;
  for (int n = 0; n < width; ++n, x += dir) {
    const u16* cost = a.cost + static_cast<std::size_t>(x) * dp;
    u16* sum = a.sum + static_cast<std::size_t>(x) * dp;
    const u16* sum_in = Accumulate ? a.sum_in + static_cast<std::size_t>(x) * dp : nullptr;
    if (Accumulate) {
      const u16* ahead = sum_in + static_cast<std::ptrdiff_t>(kAhead) * dir * dp;
      for (int d = 0; d < dp; d += 32) V::prefetch(ahead + d);
    }
    const u16* hprev = n > 0 ? a.horizontal[hsel] : zero;
    const u16 hmin = n > 0 ? hmin_prev : u16(0);
    u16* hcur = a.horizontal[hsel ^ 1];

    // Predecessors of the row-to-row paths and where their new costs go.
    const u16* vprev[K];
    u16* vcur[K];
    u16* save[K];
    reg v_min[K], v_min_p2[K];
    for (int k = 0; k < K; ++k) {
      const RowPath& r = a.rows[k];
      vcur[k] = r.path + static_cast<std::size_t>(x) * stride;
      if (kRowDx[Set][k] > 0) {
        const int s = save_slot[k];
        save[k] = r.ring + static_cast<std::size_t>(s) * stride;
        vprev[k] = r.ring + static_cast<std::size_t>(s == kRowDx[Set][k] ? 0 : s + 1) * stride;
        save_slot[k] = s == kRowDx[Set][k] ? 0 : s + 1;
      } else {
        save[k] = nullptr;
        vprev[k] = vcur[k] + pred_offset[k];
      }
      v_min[k] = V::set1(r.pred_min[x]);
      v_min_p2[k] = V::set1(r.pred_min_p2[x]);
    }

    const reg h_min = V::set1(hmin), h_min_p2 = V::set1(sat_add(hmin, a.h_p2[x]));
    reg h_acc = inf;
    reg v_acc[K], v_below[K];
    // The horizontal path: the previous, current and next chunk of the
    // predecessor. Row-to-row paths: the d - 1 neighbour of the chunk, loaded
    // before the previous chunk's store (in place, dx = 0 overwrites it).
    reg h_last = inf, h_cur = V::load(hprev);
    for (int k = 0; k < K; ++k) {
      v_acc[k] = inf;
      v_below[k] = V::load(vprev[k] - 1);
    }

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
      for (int k = 0; k < K; ++k) {
        const reg prev = V::load(vprev[k] + d);
        l = path_step<V>(c, prev, v_below[k], V::load(vprev[k] + d + 1), p1, v_min[k], v_min_p2[k]);
        v_below[k] = V::load(vprev[k] + d + V::N - 1);
        if (kRowDx[Set][k] > 0) V::store(save[k] + d, V::load(vcur[k] + d));  // the old value, read dx pixels later
        V::store(vcur[k] + d, l);
        v_acc[k] = V::min(v_acc[k], l);
        s = V::adds(s, l);
      }
      if (Accumulate) {
        V::store(sum + d, V::adds(s, V::load(sum_in + d)));
      } else {
        V::store_stream(sum + d, s);  // S of pass 1 is read again only a pass later
      }
    }
    hmin_prev = V::hmin(h_acc);
    for (int k = 0; k < K; ++k) a.rows[k].path_min[x] = V::hmin(v_acc[k]);
    hsel ^= 1;
  }
  if (!Accumulate) V::fence();
}

// Winner-takes-all of one row of S, for the left view (per pixel) and the
// right view: S(x, d) is a candidate of right index i = x + d. The right
// candidates of indices x .. x + dp - 1 live in a sliding window (the
// window buffers, reloaded at the same addresses every pixel so that store
// forwarding works); index x is final after pixel x and leaves the window.
template <class V>
void wta_row(const WtaArgs& a) {
  using reg = typename V::reg;
  const int width = a.width, dp = a.dp;
  const reg inf = V::set1(0xFFFF);
  for (int d = 0; d < dp; d += V::N) {
    V::store(a.window_min + d, inf);
    V::store(a.window_best + d, inf);
  }
  for (int x = 0; x < width; ++x) {
    const u16* s = a.sum + static_cast<std::size_t>(x) * dp;
    reg m = inf;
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
    // The best cost outside best-1..best+1.
    const reg near = V::set1(static_cast<u16>(best - 1));
    reg m2 = inf;
    for (int d = 0; d < dp; d += V::N) m2 = V::min(m2, V::exclude_near(V::load(s + d), d, near));
    a.best[x] = static_cast<u16>(best);
    a.best_cost[x] = best_cost;
    a.second_cost[x] = V::hmin(m2);
    a.cost_below[x] = best > 0 ? s[best - 1] : u16(0xFFFF);
    a.cost_above[x] = best + 1 < dp ? s[best + 1] : u16(0xFFFF);

    // Right view: update the window with S(x, .), emit index x, slide.
    reg wm = V::load(a.window_min), wb = V::load(a.window_best);
    V::lt_update(V::load(s), &wm, &wb, 0);
    a.right_min[x] = V::first(wm);
    a.right_best[x] = V::first(wb);
    for (int d = 0; d < dp; d += V::N) {
      reg nm = inf, nb = inf;
      if (d + V::N < dp) {
        nm = V::load(a.window_min + d + V::N);
        nb = V::load(a.window_best + d + V::N);
        V::lt_update(V::load(s + d + V::N), &nm, &nb, static_cast<u16>(d + V::N));
      }
      V::store(a.window_min + d, V::shift_down(wm, nm));
      V::store(a.window_best + d, V::shift_down(wb, nb));
      wm = nm;
      wb = nb;
    }
  }
  // The window now holds indices width .. width + dp - 1.
  for (int d = 0; d < dp; ++d) {
    a.right_min[width + d] = a.window_min[d];
    a.right_best[width + d] = a.window_best[d];
  }
}

}  // namespace
