// The MGM row sweep (sgm_simd.hpp: kMgmSteps, MgmArgs), written once over
// the vector type V of sgm_rows.inc and included after it by each
// instruction-set unit, so that the three paths give the same bits. Besides
// sgm_rows.inc's operations it uses V::avg(a, b) = (a + b + 1) >> 1 per u16
// lane, exact (no overflow: pavgw computes in 17 bits).

namespace {

// The part of the SGM term of a pixel q that does not depend on its
// successor: N(q, d) = min(L(q, d), L(q, d -+ 1) + P1) (below / above are
// L shifted by one lane, 0xFFFF beyond the ends, so the saturating add keeps
// them out). A successor p then takes t(q) = min(N(q, d), min L(q) + P2(p,
// q)) - min L(q), in [0, P2]: the same as path_step's min, regrouped (min is
// associative), and min over d of N(q) is min L(q).
template <class V>
inline typename V::reg mgm_neighbours(typename V::reg l, typename V::reg below, typename V::reg above,
                                      typename V::reg p1) {
  return V::min(l, V::adds(V::min(below, above), p1));
}

// Per-row inputs of the sweep (as prepare_row): the P2 towards the previous
// pixel of the sweep, and for each previous-row predecessor its min and min
// + P2 by pixel, where it exists.
template <class V>
void mgm_prepare_row(const MgmArgs& a) {
  const int width = a.width, dir = a.dir;
  const typename V::Table256 vtable = V::load_table256(a.p2_table);
  const std::uint8_t* in = a.intensity;
  prepare_span<V>(dir > 0 ? 1 : 0, dir > 0 ? width : width - 1, in, in - dir, nullptr, a.p2_table, vtable, nullptr,
                  a.h_p2);
  if (!a.intensity_prev) return;
  for (int k = 0; k < kMgmPaths; ++k)
    for (int j = 0; j < 2; ++j) {
      const MgmStep st = kMgmSteps[k][j];
      if (st.dy == 0) continue;
      const MgmPath& m = a.paths[k];
      const int shift = st.dx * dir;  // the predecessor of x is x - shift
      const int lo = shift > 0 ? shift : 0, hi = shift < 0 ? width + shift : width;
      if (lo < hi)
        prepare_span<V>(lo, hi, in, a.intensity_prev - shift, m.path_min - shift, a.p2_table, vtable,
                        m.pred_min[j], m.pred_min_p2[j]);
    }
}

// One row of an MGM pass: for each pixel in pass order and each path k,
// L = C + avg(t0, t1) over its two predecessors (V::avg rounds half up, the
// same on every path), in [0, C + P2]; the paths summed into (Accumulate:
// added to) the row of S, at most 8 x (kPadCost + 1000) over both passes,
// so u16 never wraps. The path buffers hold N (mgm_neighbours), updated in
// place: a previous-row predecessor at dx <= 0 is read before its slot is
// overwritten (chunk d + N is read before chunk d is stored), one at dx = 1
// from the ring (the old value of the previous pixel, saved just before it
// was overwritten), and the previous pixel of the sweep from the buffer
// (already this row's). Chunks as aggregate_row_chunks.
template <class V, bool Accumulate, int Chunks>
void mgm_row_chunks(const MgmArgs& a) {
  using reg = typename V::reg;
  constexpr int K = kMgmPaths;
  const int width = a.width, dp = Chunks > 0 ? Chunks * V::N : a.dp, stride = Chunks > 0 ? dp : a.stride;
  const int dir = a.dir;
  const reg p1 = V::set1(a.p1);
  const reg inf = V::set1(0xFFFF);
  const bool has_prev_row = a.intensity_prev != nullptr;
  mgm_prepare_row<V>(a);
  bool has_ring[K];
  for (int k = 0; k < K; ++k)
    has_ring[k] = (kMgmSteps[k][0].dy == 1 && kMgmSteps[k][0].dx == 1) ||
                  (kMgmSteps[k][1].dy == 1 && kMgmSteps[k][1].dx == 1);
  u16 last_min[K] = {};  // min over d of each path at the previous pixel of the sweep
  // The sum of the paths done so far at this pixel (dp <= 4032: D <= 4001).
  alignas(64) u16 partial[4032];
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
    // Each path's two predecessors (pointer, min, min + P2), and where its
    // new costs go.
    const u16* pred[K][2];
    u16 pmin[K][2], pmin_p2[K][2];
    u16* cur[K];
    u16* save[K];
    // Inside the row and below its first row every predecessor exists
    // (unrolled, the steps are constants and these tests fold away).
    const bool interior = has_prev_row && n > 0 && n + 1 < width;
#pragma GCC unroll 4
    for (int k = 0; k < K; ++k) {
      const MgmPath& m = a.paths[k];
      cur[k] = m.path + static_cast<std::size_t>(x) * stride;
      save[k] = m.ring + static_cast<std::size_t>(n & 1) * stride;
      bool exists[2];
      const u16* p[2];
      u16 mn[2], mp2[2];
#pragma GCC unroll 2
      for (int j = 0; j < 2; ++j) {
        const MgmStep st = kMgmSteps[k][j];
        if (st.dy == 0) {
          exists[j] = interior || n > 0;
          p[j] = cur[k] - static_cast<std::ptrdiff_t>(dir) * stride;
          mn[j] = last_min[k];
          mp2[j] = sat_add(last_min[k], a.h_p2[x]);
        } else {
          const int xs = x - st.dx * dir;
          exists[j] = interior || (has_prev_row && xs >= 0 && xs < width);
          p[j] = st.dx > 0 ? m.ring + static_cast<std::size_t>((n + 1) & 1) * stride
                           : m.path + static_cast<std::ptrdiff_t>(xs) * stride;
          mn[j] = exists[j] ? m.pred_min[j][x] : u16(0);
          mp2[j] = exists[j] ? m.pred_min_p2[j][x] : u16(0);
        }
      }
      if (interior) {
      } else if (!exists[0] && !exists[1]) {
        p[0] = p[1] = a.zero;
        mn[0] = mn[1] = mp2[0] = mp2[1] = 0;
      } else if (!exists[0] || !exists[1]) {
        const int e = exists[0] ? 0 : 1;
        p[1 - e] = p[e];
        mn[1 - e] = mn[e];
        mp2[1 - e] = mp2[e];
      }
      for (int j = 0; j < 2; ++j) {
        pred[k][j] = p[j];
        pmin[k][j] = mn[j];
        pmin_p2[k][j] = mp2[j];
      }
    }

    // One path at a time over all chunks, so that its predecessors' chunks
    // and penalties stay in registers (all four paths at once need about 40
    // vector registers: AVX2 has 16, AVX-512 32); the paths' sum of each
    // chunk goes through `partial`, in L1. The buffers hold each pixel's
    // neighbour term (mgm_neighbours), computed once when the pixel is done
    // rather than by each of its two successors; chunk d's needs chunk d + N
    // of L, so the store lags one chunk behind.
    for (int k = 0; k < K; ++k) {
      reg acc = inf;
      const reg m0 = V::set1(pmin[k][0]), m1 = V::set1(pmin[k][1]);
      const reg mp0 = V::set1(pmin_p2[k][0]), mp1 = V::set1(pmin_p2[k][1]);
      const u16* q0 = pred[k][0];
      const u16* q1 = pred[k][1];
      u16* out = cur[k];
      u16* saved = has_ring[k] ? save[k] : nullptr;
      // L at chunk e: C + avg(t0, t1), t = min(N(q), min L(q) + P2) - min L(q).
      const auto path_cost = [&](int e) {
        const reg t0 = V::sub(V::min(V::load(q0 + e), mp0), m0);
        const reg t1 = V::sub(V::min(V::load(q1 + e), mp1), m1);
        return V::add(V::load(cost + e), V::avg(t0, t1));
      };
      reg l = path_cost(0);
      reg carry = V::edge_carry(l, inf);
      for (int d = 0; d < dp; d += V::N) {
        // Loads chunk d + N of the predecessors before chunk d of `out` is
        // stored (a predecessor at dx = 0 is `out` itself, one row back).
        const reg l_next = d + V::N < dp ? path_cost(d + V::N) : inf;
        reg below, above;
        V::neighbours(&carry, l, l_next, &below, &above);
        const reg nb = mgm_neighbours<V>(l, below, above, p1);
        if (saved) V::store(saved + d, V::load(out + d));  // the old value, read by the next pixel
        V::store(out + d, nb);
        acc = V::min(acc, l);
        if (k == 0) {
          V::store(partial + d, l);
        } else if (k + 1 < K) {
          V::store(partial + d, V::add(V::load(partial + d), l));
        } else {
          const reg s = V::add(V::load(partial + d), l);
          if (Accumulate) {
            V::store(sum + d, V::add(s, V::load(sum_in + d)));
          } else {
            V::store_stream(sum + d, s);  // S of pass 1 is read again only a pass later
          }
        }
        l = l_next;
      }
      const u16 m = V::hmin(acc);
      a.paths[k].path_min[x] = m;
      last_min[k] = m;
    }
  }
  if (!Accumulate) V::fence();
}

template <class V, bool Accumulate>
void mgm_row(const MgmArgs& a) {
  switch (a.dp / V::N) {
    case 2: return mgm_row_chunks<V, Accumulate, 2>(a);
    case 4: return mgm_row_chunks<V, Accumulate, 4>(a);
    case 8: return mgm_row_chunks<V, Accumulate, 8>(a);
    default: return mgm_row_chunks<V, Accumulate, 0>(a);
  }
}

}  // namespace
