// The SGM row loops, written once over a vector type V and included by each
// instruction-set translation unit (sgm_portable.cpp, sgm_avx2.cpp,
// sgm_avx512.cpp) inside its own namespace and target pragma. Everything
// here has internal linkage and uses no standard-library templates, so no
// code compiled for a wider instruction set can leak into other units.
//
// V provides: reg, N (lanes of u16), load/store (unaligned), set1, adds,
// subs (saturating u16), add, sub (wrapping u16), min, max, bxor, hmin, first
// (lane 0), iota(d0) (lane i = d0 + i), popcnt8 (the popcount of each byte,
// in that byte) and sum_bytes (lane = its low byte + its high byte) for the
// census cost (not used by units that write their own), shift_down(cur, next)
// (lane i = cur[i + 1], lane N - 1 = next[0]), the d -+ 1 neighbours of the
// chunks of a row sweep, chunk after chunk: carry = edge_carry(first, inf)
// before the first chunk, then neighbours(&carry, cur, next, &below, &above)
// for each (below: lane i = cur[i - 1], lane 0 = the previous chunk's
// lane N - 1 or 0xFFFF before the first; above: lane i = cur[i + 1], lane
// N - 1 = next[0]), kSweepGroup (how many paths a row sweep keeps in
// registers at once), lt_update(s, &min, &arg, d0) (where s <
// min: min = s, arg = d0 + lane), hmin_key(m, arg) (the least of the
// lanes' m << 16 | arg, as u32), select_le(a, b, x, y) (x where a <= b as
// u16, else y), store_stream (a store that may bypass the caches, 64-byte
// aligned), fence (orders those stores), prefetch (a hint; no effect on
// results), load_u8 (N bytes zero-extended to lanes) and a 256-entry u16
// table lookup per lane (Table256, load_table256, lookup256).

namespace {

using u16 = std::uint16_t;

// One path update for a chunk of disparities: prev holds the predecessor's
// costs at these disparities, below / above the same shifted by one lane
// (d - 1, d + 1), taken from registers rather than reloaded from memory
// (an unaligned load crosses a cache line, and costs about two aligned
// ones; one of a just-stored vector also stalls store forwarding).
// L = C + min(prev, min(below, above) + P1, min_prev + P2) - min_prev; the
// saturating add is monotone, so min(b, a) + P1 = min(b + P1, a + P1).
// Only that add can saturate (below and above are 0xFFFF beyond the ends):
// t = min(...) lies in [min_prev, min_prev + P2], so L lies in [0, C + P2],
// at most kPadCost + 1000 = 4072, and C + t below 2^16. Plain wrapping adds
// (faster on some CPUs: Zen 5 issues them on twice as many ports) give the
// same results, and sums of up to 16 such L fit in u16 too.
template <class V>
inline typename V::reg path_step(typename V::reg cost, typename V::reg prev, typename V::reg below,
                                 typename V::reg above, typename V::reg p1, typename V::reg prev_min,
                                 typename V::reg prev_min_p2) {
  typename V::reg t = V::adds(V::min(below, above), p1);
  t = V::min(t, prev);
  t = V::min(t, prev_min_p2);
  return V::sub(V::add(cost, t), prev_min);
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

// CensusRowFn: the planes cleared, then one census_bits_row per offset.
template <class T>
void census_row(const T* rows, std::size_t padded_width, int cw, int ch, int n, u16* const* planes) {
  const int rw = cw / 2, rh = ch / 2;
  const T* centre = rows + static_cast<std::size_t>(rh) * padded_width + rw;
  for (int k = 0; k * 16 < cw * ch - 1; ++k)
    for (int x = 0; x < n; ++x) planes[k][x] = 0;
  int j = 0;
  for (int dy = 0; dy < ch; ++dy)
    for (int dx = 0; dx < cw; ++dx) {
      if (dy == rh && dx == rw) continue;
      census_bits_row(planes[j / 16], rows + static_cast<std::size_t>(dy) * padded_width + dx, centre, n);
      ++j;
    }
}

// NormalizeFn: the rounding of `normalized` in sgm.cpp as selections, so
// that the compiler vectorizes the loop (the conversions only ever see
// values in [0, 255]).
void normalize_f32_row(const float* in, int n, double lo, double scale, std::uint8_t* intensity,
                       std::uint8_t* valid) {
  for (int x = 0; x < n; ++x) {
    const float v = in[x];
    const double t = (static_cast<double>(v) - lo) * scale;
    const bool low = !(t >= 0.5);  // rounds to 0 or below, or NaN
    const bool high = t >= 254.5;
    const bool huge = t >= 0x1p63;
    const double c = low ? 0.0 : high ? 255.0 : t;
    const int r = static_cast<int>(c);  // c >= 0: truncation, then half up
    const int rounded = r + (c - static_cast<double>(r) >= 0.5);
    intensity[x] = static_cast<std::uint8_t>(low ? 0 : high ? (huge ? 0 : 255) : rounded);
    valid[x] = v == v;
  }
}

// lround of a float of magnitude below 2^31: truncate, then step away from
// zero when the (exact) fraction reaches one half.
inline int round_half_away(float v) {
  const int t = static_cast<int>(v);
  const float f = v - static_cast<float>(t);
  return t + (f >= 0.5f) - (f <= -0.5f);
}

// FixedPointFn: round_half_away of 16 D; NaN lanes compute on 0 and are
// replaced.
void disparity_fixed_point_row(const float* disparity, std::size_t n, short invalid, short* out) {
  for (std::size_t i = 0; i < n; ++i) {
    const float d16 = disparity[i] * 16.0f;
    const bool nan = d16 != d16;
    out[i] = nan ? invalid : static_cast<short>(round_half_away(nan ? 0.0f : d16));
  }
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
  // Local copies: the stores may alias anything, a's fields included.
  const u16* right[Planes];
  for (int k = 0; k < Planes; ++k) right[k] = a.right[k];
  const u16* const lane_pad = a.lane_pad;
  for (int x = 0; x < a.width; ++x) {
    reg l[Planes];
    for (int k = 0; k < Planes; ++k) l[k] = V::set1(a.left[k][x]);
    u16* out = a.cost + static_cast<std::size_t>(x) * dp;
    const u16* floor = a.floor + x;
    const bool valid = a.left_valid[x] != 0;
    for (int d = 0; d < dp; d += V::N) {
      // Byte popcounts summed over the planes (at most 4 x 8 per byte, so
      // u16 adds never carry across bytes), then the two bytes of each lane.
      reg bytes = V::popcnt8(V::bxor(l[0], V::load(right[0] + x + d)));
      for (int k = 1; k < Planes; ++k) bytes = V::add(bytes, V::popcnt8(V::bxor(l[k], V::load(right[k] + x + d))));
      reg c = V::sum_bytes(bytes);  // <= 64
      c = V::max(c, V::load(floor + d));
      if (!valid) c = cmax;
      if (d >= full) c = V::max(c, V::load(lane_pad + d));  // kPadCost in lanes d >= D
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

// The paths of one pixel of a row's sweep: path 0 is the horizontal one,
// path 1 + k the row-to-row path k.
template <int P>
struct PixelPaths {
  const u16* prev[P];  // the predecessor's costs, dp lanes
  u16* out[P];         // where this pixel's costs go (dp lanes)
  u16* save[P];        // row-to-row paths with dx > 0: the ring slot that keeps out's old value
  u16 min[P];          // the predecessor's min over d
  u16 min_p2[P];       // that + P2 (saturated)
  u16 new_min[P];      // written: this pixel's min over d
};

// dx of path p of a PixelPaths (0 for the horizontal path).
constexpr int path_dx(int set, int p) { return p == 0 ? 0 : kRowDx[set][p - 1]; }

// Paths P0 <= p < P1 of one pixel, over every chunk of disparities: the new
// costs into px.out (after saving the old ones of a dx > 0 path into its
// ring slot) and their minima into px.new_min. Their sum goes to `partial`
// (dp lanes) when later paths follow (P1 < P), and is added to it when
// earlier ones came first (P0 > 0); the last group completes the row of S:
// S = the sum (first pass, a streaming store) or sum = sum_in + the sum.
// Every path keeps its predecessor's chunk and the neighbours' carry in
// registers (V::neighbours), and loads the next chunk one ahead, before
// this chunk's store (in place, dx = 0 overwrites it).
// Always inlined into the pixel loop: a call per pixel and group would
// pass px through memory.
template <class V, int Set, bool Accumulate, int Chunks, int P0, int P1, int P>
[[gnu::always_inline]] inline void sweep_group(PixelPaths<P>& px, const u16* cost, u16* partial, u16* sum, const u16* sum_in, int dp,
                        typename V::reg p1) {
  using reg = typename V::reg;
  constexpr int G = P1 - P0;
  const reg inf = V::set1(0xFFFF);
  // Local copies: the stores may alias anything, px's fields included.
  const u16* prev[G];
  u16* out[G];
  u16* save[G];
  reg cur[G], carry[G], acc[G], pmin[G], pmin_p2[G];
  for (int g = 0; g < G; ++g) {
    prev[g] = px.prev[P0 + g];
    out[g] = px.out[P0 + g];
    save[g] = px.save[P0 + g];
    cur[g] = V::load(prev[g]);
    carry[g] = V::edge_carry(cur[g], inf);
    acc[g] = inf;
    pmin[g] = V::set1(px.min[P0 + g]);
    pmin_p2[g] = V::set1(px.min_p2[P0 + g]);
  }
  const auto chunk = [&](int d, bool more) {
    const reg c = V::load(cost + d);
    reg s = P0 > 0 ? V::load(partial + d) : V::set1(0);
    for (int g = 0; g < G; ++g) {
      const reg next = more ? V::load(prev[g] + d + V::N) : inf;
      reg below, above;
      V::neighbours(&carry[g], cur[g], next, &below, &above);
      const reg l = path_step<V>(c, cur[g], below, above, p1, pmin[g], pmin_p2[g]);
      cur[g] = next;
      if (path_dx(Set, P0 + g) > 0) V::store(save[g] + d, V::load(out[g] + d));  // the old value, read dx pixels later
      V::store(out[g] + d, l);
      acc[g] = V::min(acc[g], l);
      s = P0 == 0 && g == 0 ? l : V::add(s, l);  // at most 16 x 4072: no wrap
    }
    if (P1 < P) V::store(partial + d, s);
    else if (Accumulate) V::store(sum + d, V::add(s, V::load(sum_in + d)));
    else V::store_stream(sum + d, s);  // S of pass 1 is read again only a pass later
  };
  if constexpr (Chunks > 0) {  // unrolled: `more` and the offsets are constants
#pragma GCC unroll 16
    for (int j = 0; j < Chunks; ++j) chunk(j * V::N, j + 1 < Chunks);
  } else {
    for (int d = 0; d < dp; d += V::N) chunk(d, d + V::N < dp);
  }
  for (int g = 0; g < G; ++g) px.new_min[P0 + g] = V::hmin(acc[g]);
}

// The paths of a pixel in groups of at most V::kSweepGroup, one group after
// the other (each group's registers fit the ISA's register file).
template <class V, int Set, bool Accumulate, int Chunks, int P0, int P>
[[gnu::always_inline]] inline void sweep_groups(PixelPaths<P>& px, const u16* cost, u16* partial, u16* sum, const u16* sum_in, int dp,
                         typename V::reg p1) {
  constexpr int P1 = P0 + V::kSweepGroup < P ? P0 + V::kSweepGroup : P;
  sweep_group<V, Set, Accumulate, Chunks, P0, P1, P>(px, cost, partial, sum, sum_in, dp, p1);
  if constexpr (P1 < P) sweep_groups<V, Set, Accumulate, Chunks, P1, P>(px, cost, partial, sum, sum_in, dp, p1);
}

// One row of one pass: for each pixel in pass order, the horizontal path and
// the row-to-row paths of path set `Set`, summed into (Accumulate: added to)
// the row of S. The row-to-row path buffers are updated in place (one row
// each, so they stay in L2): a path whose predecessor lies at x or ahead of
// the sweep (dx <= 0) reads it before it is overwritten, from the pad slots
// of zeros beyond the row's ends when it lies outside; a path whose
// predecessor lies behind (dx > 0) reads the old value from a small ring
// filled just before each pixel is overwritten (its slots 1..dx start as
// zeros: the first dx pixels have no predecessor). Every path takes the
// d +- 1 neighbours of its predecessor as lane shifts of aligned chunks in
// registers: on a 500² tile at D = 128 that is 11 % faster than unaligned
// loads of the row-to-row paths' neighbours (31.4 -> 28.0 ms).
//
// Chunks > 0: dp = Chunks * N known at compile time (the chunk loop unrolls;
// about 5 % faster on a 500² tile at D = 128); 0: any dp.
template <class V, int Set, bool Accumulate, int Chunks>
void aggregate_row_chunks(const AggregateArgs& a) {
  constexpr int K = kRowPathCount[Set];
  const int width = a.width, dp = Chunks > 0 ? Chunks * V::N : a.dp, stride = Chunks > 0 ? dp : a.stride;
  const int dir = a.dir;
  const typename V::reg p1 = V::set1(a.p1);
  const typename V::reg zeros = V::set1(0);
  const u16* zero = a.zero;
  u16* const partial = a.partial;
  prepare_row<V, Set>(a);
  // Ring slots: pixel n of the sweep saves into slot n mod (dx + 1) and
  // reads its predecessor's old value from slot (n + 1) mod (dx + 1), both
  // computed from n: a slot counter kept in an array made the compiler move
  // its stores out of the pixel loop and, since any vector store of the
  // sweep might alias it, keep a stack copy of every one of them.
  std::ptrdiff_t pred_offset[K];  // dx <= 0: predecessor - current, in u16
  for (int k = 0; k < K; ++k) {
    const int dx = kRowDx[Set][k];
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
    PixelPaths<K + 1> px;
    px.prev[0] = n > 0 ? a.horizontal[hsel] : zero;
    px.out[0] = a.horizontal[hsel ^ 1];
    px.save[0] = nullptr;
    px.min[0] = n > 0 ? hmin_prev : u16(0);
    px.min_p2[0] = sat_add(px.min[0], a.h_p2[x]);
    // Predecessors of the row-to-row paths and where their new costs go.
    for (int k = 0; k < K; ++k) {
      const RowPath& r = a.rows[k];
      u16* out = r.path + static_cast<std::size_t>(x) * stride;
      px.out[1 + k] = out;
      if (kRowDx[Set][k] > 0) {
        const unsigned slots = kRowDx[Set][k] + 1;
        px.save[1 + k] = r.ring + static_cast<std::size_t>(unsigned(n) % slots) * stride;
        px.prev[1 + k] = r.ring + static_cast<std::size_t>((unsigned(n) + 1) % slots) * stride;
      } else {
        px.save[1 + k] = nullptr;
        px.prev[1 + k] = out + pred_offset[k];
      }
      px.min[1 + k] = r.pred_min[x];
      px.min_p2[1 + k] = r.pred_min_p2[x];
    }
    sweep_groups<V, Set, Accumulate, Chunks, 0, K + 1>(px, cost, partial, sum, sum_in, dp, p1);
    hmin_prev = px.new_min[0];
    for (int k = 0; k < K; ++k) a.rows[k].path_min[x] = px.new_min[1 + k];
    hsel ^= 1;
  }
  if (!Accumulate) V::fence();
}

// The row sweep for this row's dp: compiled for 2, 4 and 8 chunks (D = 64,
// 128 and 256 on AVX-512; 32, 64 and 128 on AVX2), otherwise the loop over
// any number of chunks.
template <class V, int Set, bool Accumulate>
void aggregate_row(const AggregateArgs& a) {
  switch (a.dp / V::N) {
    case 2: return aggregate_row_chunks<V, Set, Accumulate, 2>(a);
    case 4: return aggregate_row_chunks<V, Set, Accumulate, 4>(a);
    case 8: return aggregate_row_chunks<V, Set, Accumulate, 8>(a);
    default: return aggregate_row_chunks<V, Set, Accumulate, 0>(a);
  }
}

// The uniqueness test of a left pixel: its best cost is at most
// unique_factor times the least cost outside best-1..best+1 (none: unique).
inline bool is_unique(u16 best_cost, u16 second_cost, double unique_factor) {
  return (second_cost == 0xFFFF) | !(double(best_cost) > unique_factor * double(second_cost));
}

// Winner-takes-all costs of one row of S, for the left view (per pixel) and
// the right view: S(x, d) is a candidate of right index i = x + d. Per
// pixel, one pass over its S: per lane, the least S with its first d
// (lt_update; later chunks only replace it when strictly less) and the
// second least S of the lane (the least of the others, ties included). The
// pixel's best cost is the least lane minimum and its d the least d of the
// lanes that reach it: one horizontal min of the keys S << 16 | d.
// Best-1..best+1 fall in three different lanes, so the least S outside them
// is the lane minimum where the lane's own d lies outside that range and the
// lane's second least where it lies inside.
// Then a second pass over the same S (in L1 by now) offers the pixel's
// candidates to the right view, only when the pixel passes the uniqueness
// test (an ambiguous left pixel's flat S would otherwise win the right
// winners of many indices and fail good pixels in the left-right check).
// The right candidates of indices x .. x + dp - 1 live in a sliding window;
// index x is final after pixel x and leaves the window (every chunk shifts
// down by one lane). With Chunks > 0 (dp = Chunks * N, few enough to fit)
// the window stays in registers; with Chunks = 0 it lives in the window
// buffers, reloaded at the same addresses every pixel so that store
// forwarding works. Both do the same operations in the same order, so they
// give the same results.
template <class V, int Chunks>
void wta_costs(const WtaArgs& a) {
  using reg = typename V::reg;
  const int width = a.width, dp = Chunks > 0 ? Chunks * V::N : a.dp;
  const double unique_factor = a.unique_factor;
  // Local copies: the vector stores may alias anything, a's fields included.
  u16* const window_min = a.window_min;
  u16* const window_best = a.window_best;
  const reg inf = V::set1(0xFFFF), two = V::set1(2), zeros = V::set1(0);
  constexpr int kRegs = Chunks > 0 ? Chunks : 1;
  reg wmin[kRegs], wbest[kRegs];
  for (int k = 0; k < kRegs; ++k) wmin[k] = wbest[k] = inf;
  if (Chunks == 0)
    for (int d = 0; d < dp; d += V::N) {
      V::store(window_min + d, inf);
      V::store(window_best + d, inf);
    }
  for (int x = 0; x < width; ++x) {
    const u16* s = a.sum + static_cast<std::size_t>(x) * dp;
    reg c = V::load(s);
    reg m = c, arg = V::iota(0), m2 = inf;
    for (int d = V::N; d < dp; d += V::N) {
      c = V::load(s + d);
      m2 = V::min(m2, V::max(m, c));
      V::lt_update(c, &m, &arg, static_cast<u16>(d));
    }
    const std::uint32_t key = V::hmin_key(m, arg);
    const u16 best_cost = static_cast<u16>(key >> 16), best = static_cast<u16>(key);
    const reg near = V::sub(arg, V::set1(static_cast<u16>(best - 1)));  // 0..2 inside best-1..best+1
    const u16 second = V::hmin(V::select_le(near, two, m2, m));
    a.best[x] = best;
    a.best_cost[x] = best_cost;
    a.second_cost[x] = second;
    a.cost_below[x] = best > 0 ? s[best - 1] : u16(0xFFFF);
    a.cost_above[x] = best + 1 < dp ? s[best + 1] : u16(0xFFFF);

    // Right view: update the window with S(x, .) (0xFFFF, no candidate, for
    // an ambiguous pixel), emit index x, slide.
    const reg offer = is_unique(best_cost, second, unique_factor) ? zeros : inf;
    c = V::max(V::load(s), offer);
    reg wm = Chunks > 0 ? wmin[0] : V::load(window_min), wb = Chunks > 0 ? wbest[0] : V::load(window_best);
    V::lt_update(c, &wm, &wb, 0);
    a.right_min[x] = V::first(wm);
    a.right_best[x] = V::first(wb);
    for (int d = V::N, k = 1; d < dp; d += V::N, ++k) {
      c = V::max(V::load(s + d), offer);
      if constexpr (Chunks > 0) {
        V::lt_update(c, &wmin[k], &wbest[k], static_cast<u16>(d));
        wmin[k - 1] = V::shift_down(wm, wmin[k]);
        wbest[k - 1] = V::shift_down(wb, wbest[k]);
        wm = wmin[k];
        wb = wbest[k];
      } else {
        reg nm = V::load(window_min + d), nb = V::load(window_best + d);
        V::lt_update(c, &nm, &nb, static_cast<u16>(d));
        V::store(window_min + d - V::N, V::shift_down(wm, nm));
        V::store(window_best + d - V::N, V::shift_down(wb, nb));
        wm = nm;
        wb = nb;
      }
    }
    if constexpr (Chunks > 0) {
      wmin[Chunks - 1] = V::shift_down(wm, inf);
      wbest[Chunks - 1] = V::shift_down(wb, inf);
    } else {
      V::store(window_min + dp - V::N, V::shift_down(wm, inf));
      V::store(window_best + dp - V::N, V::shift_down(wb, inf));
    }
  }
  // The window now holds indices width .. width + dp - 1.
  if constexpr (Chunks > 0)
    for (int k = 0; k < Chunks; ++k) {
      V::store(window_min + k * V::N, wmin[k]);
      V::store(window_best + k * V::N, wbest[k]);
    }
  for (int d = 0; d < dp; ++d) {
    a.right_min[width + d] = window_min[d];
    a.right_best[width + d] = window_best[d];
  }
}

// Offset in [-0.5, 0.5] of the minimum of the curve through (-1, below),
// (0, at), (1, above), where at is the least of the three: a parabola, or
// two lines of opposite slopes (equiangular; suits the V-shaped SGM costs).
// 0 unless `fit`.
//
// This and the loops below are written for the compiler's vectorizer: no
// branches (& and | rather than && and ||) and no floating-point operation
// under a condition (it may not move one that could raise an exception), so
// a skipped fit divides 0 (returning +0) and the disparities are computed
// for every pixel before a second loop replaces the rejected ones by NaN.
inline double subpixel_offset(int below, int at, int above, bool equiangular, bool fit) {
  const int denom = equiangular ? (below > above ? below : above) - at : below - 2 * at + above;
  // Not a minimum of the three (ties on a slope) or flat: no offset.
  const bool use = fit & (below >= at) & (above >= at) & (denom > 0);
  // Masked rather than selected: the compiler would move the conversion to
  // double into the branches of a selection.
  const int numerator = (below - above) & -static_cast<int>(use);
  return numerator / (2.0 * (denom > 0 ? denom : 1));
}

// The left disparity of each pixel: the best d, refined by the sub-pixel fit
// where both neighbours d - 1 and d + 1 are real disparities, unless the
// left pixel is invalid, the match lies outside the right view (or on an
// invalid right pixel) or fails the uniqueness test.
inline void left_disparities(const WtaArgs& a) {
  const int D = a.disparities, width = a.width, dmin = a.dmin;
  const bool subpixel = a.subpixel, equiangular = a.equiangular;
  const double unique_factor = a.unique_factor;
  const u16 *best_d = a.best, *best_cost = a.best_cost, *second_cost = a.second_cost;
  const u16 *below = a.cost_below, *above = a.cost_above, *match_floor = a.match_floor;
  const std::uint8_t* left_valid = a.left_valid;
  float* disparity = a.disparity;
  for (int x = 0; x < width; ++x) a.match_floor[x] = a.right_floor[x + best_d[x]];  // best < dp: inside the row
  for (int x = 0; x < width; ++x) {
    const int best = best_d[x];
    const bool fit = subpixel & (best > 0) & (best + 1 < D);
    disparity[x] = static_cast<float>((dmin + best) + subpixel_offset(below[x], best_cost[x], above[x], equiangular, fit));
  }
  const float nan = __builtin_nanf("");
  std::int64_t input = 0, border = 0, uniqueness = 0;
  for (int x = 0; x < width; ++x) {
    const int best = best_d[x];
    const bool valid = left_valid[x] != 0;
    const bool inside = (best < D) & (match_floor[x] == 0);
    const u16 second = second_cost[x];
    const bool unique = is_unique(best_cost[x], second, unique_factor);
    input += !valid;
    border += valid & !inside;
    uniqueness += valid & inside & !unique;
    disparity[x] = valid & inside & unique ? disparity[x] : nan;
  }
  a.counts->input += input;
  a.counts->border += border;
  a.counts->uniqueness += uniqueness;
}

// The right disparity of each index i: D_R = -(dmin + d) for the winner
// (x = i - d, d) when it is a real disparity of a valid left pixel and the
// right pixel exists, with the sub-pixel fit along the diagonal of S through
// S(x + 1, d - 1), S(x, d), S(x - 1, d + 1) (the neighbouring candidates of
// the same index). First the scattered reads (a plain loop; x and d are
// clamped so that every read stays inside the row, to 1..width - 2 and
// 1..dp - 2 for the neighbours, which a row narrower than 3 pixels never
// uses), then loops that vectorize.
inline void right_disparities(const WtaArgs& a) {
  const int D = a.disparities, width = a.width, dp = a.dp, row_len = width + dp, dmin = a.dmin;
  const bool subpixel = a.subpixel, equiangular = a.equiangular;
  const u16* right_best = a.right_best;
  std::uint8_t* winner_valid = a.winner_valid;
  u16 *below = a.right_below, *above = a.right_above;
  const bool room = width >= 3;
  for (int i = 0; i < row_len; ++i) {
    const int d = right_best[i], x = i - d;
    const int xv = x < 0 ? 0 : x >= width ? width - 1 : x;
    const int xn = xv < 1 ? 1 : xv > width - 2 ? width - 2 : xv, dn = d < 1 ? 1 : d > dp - 2 ? dp - 2 : d;
    winner_valid[i] = a.left_valid[xv];
    below[i] = a.sum[room ? static_cast<std::size_t>(xn + 1) * dp + dn - 1 : 0];
    above[i] = a.sum[room ? static_cast<std::size_t>(xn - 1) * dp + dn + 1 : 0];
  }
  const u16* at = a.right_min;  // right_min[i] = S(x, d)
  float* right_disparity = a.right_disparity;
  // 1 <= x <= width - 2 as one unsigned comparison (the compiler does not
  // vectorize this loop with separate ones).
  const unsigned inner = width > 2 ? static_cast<unsigned>(width - 2) : 0u;
  for (int i = 0; i < row_len; ++i) {
    const int d = right_best[i], x = i - d;
    const bool fit = subpixel & (d > 0) & (d + 1 < D) & (static_cast<unsigned>(x - 1) < inner);
    right_disparity[i] = static_cast<float>(-(dmin + (d + subpixel_offset(below[i], at[i], above[i], equiangular, fit))));
  }
  const float nan = __builtin_nanf("");
  for (int i = 0; i < row_len; ++i) {
    const int d = right_best[i], x = i - d;
    const bool valid = (d < D) & (x >= 0) & (x < width) & (i >= a.right_begin) & (i < a.right_end) &
                       (winner_valid[i] != 0);
    right_disparity[i] = valid ? right_disparity[i] : nan;
  }
}

// Left-right check on integer disparities (comparing the sub-pixel values
// of both views would add the noise of two fits to the difference and
// reject good pixels): a left disparity D survives when one of the two
// integer disparities around it (its winner d and the neighbour on the side
// of its sub-pixel offset, i.e. floor(D) and ceil(D) in index units) is
// confirmed by the right view: the right winner at index i = x + c has a
// valid right disparity and |d_R - c| <= lr_max_diff.
inline void lr_check(const WtaArgs& a) {
  const int width = a.width, row_len = width + a.dp, dmin = a.dmin;
  const double lr_max_diff = a.lr_max_diff;
  const u16* best = a.best;
  const u16* right_best = a.right_best;
  const float* right_disparity = a.right_disparity;
  float* disparity = a.disparity;
  const float nan = __builtin_nanf("");
  int rejected = 0;
  for (int x = 0; x < width; ++x) {
    const float d = disparity[x];
    if (d != d) continue;
    const int b = best[x];
    const float offset = d - static_cast<float>(dmin + b);
    const int candidates[2] = {b, b + (offset > 0) - (offset < 0)};
    bool confirmed = false;
    for (const int c : candidates) {
      const int i = x + c;
      if (c < 0 || i < 0 || i >= row_len || right_disparity[i] != right_disparity[i]) continue;
      const int diff = int(right_best[i]) - c;
      confirmed = confirmed || double(diff < 0 ? -diff : diff) <= lr_max_diff;
    }
    rejected += !confirmed;
    disparity[x] = confirmed ? d : nan;
  }
  a.counts->lr += rejected;
}

// Steps 3 and 4 of one row: the costs, then both views' disparities and the
// left-right check.
template <class V>
void wta_row(const WtaArgs& a) {
  // The window in registers when it takes at most 8 of them (4 chunks on
  // AVX-512, 2 on AVX2), which leaves room for the rest of the loop.
  switch (a.dp * 2 <= 8 * V::N ? a.dp / V::N : 0) {
    case 1: wta_costs<V, 1>(a); break;
    case 2: wta_costs<V, 2>(a); break;
    case 3: wta_costs<V, 3>(a); break;
    case 4: wta_costs<V, 4>(a); break;
    default: wta_costs<V, 0>(a); break;
  }
  left_disparities(a);
  right_disparities(a);
  if (a.lr_max_diff >= 0) lr_check(a);
}

}  // namespace
