// Semi-global matching (Hirschmuller 2008) of a rectified stereo pair, or
// with MGM's aggregation (Facciolo et al. 2015, step 2 below).
//
// sgm_match() computes, for every pixel p of the reference (left) view, the
// disparity D(p) = q_x - p_x of its match q = (p_x + D, p_y) in the secondary
// (right) view, for D in [dmin, dmax] (negative values allowed). Conventions
// (DESIGN.md section 3): x = column, y = row, the centre of the top-left pixel
// of the chip is (0, 0); views carry their global origin, and the match of the
// left pixel (x, y) is looked up at global (x + D, y) of the right view, so a
// tile's views can sit anywhere in the chip. Invalid disparities are NaN.
//
// The method, step by step:
//  1. Matching cost per pixel and disparity, a small integer in [0, 63]:
//     census (the Hamming distance between census bit strings of a w x h
//     window, 5x5 up to 9x7) or AD+gradient (truncated absolute differences of
//     the normalized intensity and of its horizontal gradient). Matches that
//     fall outside the right view cost the maximum.
//  2. Path aggregation along 8 directions (or 4, or 16) with penalties P1
//     (disparity change of one) and P2 (larger jumps); P2 is lowered where
//     the intensity changes along the path: P2(dI) = max(P1, P2 * g / (g +
//     dI)), dI the absolute difference of normalized intensities (0..255) of
//     consecutive path pixels, g = p2_gradient_scale (0 disables the
//     adaptation). Path costs are 16-bit (saturating; they stay bounded by
//     construction). The aggregation runs in two passes, each one sweep over
//     the rows (top-down, left to right; then bottom-up, right to left) that
//     carries half of the paths at once: with step (sx, sy) from a pixel to
//     its successor, pass 1 has (1, 0), (0, 1), (1, 1), (-1, 1) and pass 2
//     the opposites; 4 paths keep (1, 0), (0, 1) and opposites; 16 paths add
//     Hirschmuller's knight moves (2, 1), (-2, 1), (1, 2), (-1, 2) and
//     opposites, the (+-1, 2) ones linking a row to the row two back. Each
//     row-to-row path keeps one row of path costs (two for the (+-1, 2)
//     steps), W x Dp x 2 bytes, small enough for L2. Only the summed cost S
//     of pass 1 (W x H x Dp x 2 bytes) is stored, then read back (with
//     software prefetch) and completed by pass 2 row by row; the matching
//     cost is recomputed per row in each pass instead of being stored.
//     MGM aggregation (SgmOptions::aggregation = Mgm; Facciolo, de
//     Franchis, Meinhardt, BMVC 2015) replaces each path's recursion
//     L_r(p, d) = C(p, d) + min_d' (L_r(p - r, d') + V(d, d')) - min L_r(p - r)
//     by C(p, d) + avg(t(q1), t(q2)) over TWO predecessors q1, q2 of p on
//     the same path's costs, t(q) = min_d' (L_r(q, d') + V(d, d')) - min
//     L_r(q) (V: 0, P1, P2 as above, P2 adapted to the intensity step from q
//     to p), avg(a, b) = (a + b + 1) / 2 in integers (rounding half up; the
//     same on every SIMD path), so that each path collects a 2D cone of the
//     image and SGM's streaks along the path directions fade. The two
//     predecessors must be computed earlier in the sweep, which in our two
//     passes leaves the four causal neighbours of each sweep (pass 1: left,
//     upper-left, up, upper-right; pass 2 the opposites); the 8 paths take
//     the pairs {left, upper-left}, {upper-left, upper-right}, {up, left},
//     {upper-right, up} and their opposites: the paper's perpendicular pairs
//     where both lie in the sweep, 45-degree pairs otherwise, so that every
//     45-degree sector of each pass's half-plane lies in two cones
//     (sgm_simd.hpp: kMgmSteps). At the view's border a missing predecessor
//     is replaced by the other one (the path is then SGM's 1D path). MGM
//     runs with 8 paths only; it keeps one more row buffer per pass than SGM
//     (sgm_scratch_bytes counts it) and its aggregation takes about 1.7-1.9
//     times SGM's (two predecessors per path).
//  3. Winner-takes-all on S, sub-pixel refinement of the winner d from
//     S(d-1), S(d), S(d+1) (by default two lines of opposite slopes,
//     "equiangular", which suits the V-shaped minima of census-based SGM
//     costs; or a parabola), uniqueness test (the best cost must be at most
//     (1 - uniqueness_ratio) times the best cost outside d-1..d+1).
//  4. Right-view disparities by winner-takes-all along the diagonals of the
//     same S (no second matching run), among the left pixels that pass the
//     uniqueness test (an ambiguous pixel's flat costs would otherwise win
//     many right pixels), and a left-right consistency check on integer
//     disparities: keep D(p) when floor(D) or ceil(D) is confirmed, i.e. the
//     right winner d_R at q = p + c (c = floor(D) or ceil(D)) exists and
//     |d_R - c| <= lr_max_diff (OpenCV's disp12MaxDiff rule). Comparing the
//     sub-pixel values of both views would add the noise of two fits and
//     reject good pixels.
//  5. A 3 x 3 median of the valid disparities (median_filter): each pixel
//     takes the median of the valid values of its neighbourhood when more
//     than half of it is valid, NaN otherwise; it fills isolated holes,
//     removes isolated values and reduces the noise of the sub-pixel
//     estimates.
//  6. Removal of speckles: connected regions (4-neighbours, disparity steps
//     <= speckle_max_diff) of at most speckle_max_size pixels.
//
// SIMD: the census transform's inner loop, the cost, the aggregation and
// the winner-takes-all with the checks of steps 3-4 have AVX-512 (avx512bw/vl/dq; VPOPCNTW where the CPU
// has avx512bitalg), AVX2 and portable implementations that give
// bit-identical results (integer arithmetic throughout; the same
// 32-disparity padding everywhere). The path
// is chosen at run time (SgmOptions::simd, SimdPath::Auto = the best the CPU
// has); a build with TESSERA_SIMD=PORTABLE makes Auto mean Portable. The
// census strings are kept as 16-bit planes so that the Hamming distances of
// 32 disparities are a few 16-bit popcounts.
//
// Memory: sgm_scratch_bytes() tells the bytes sgm_match needs for given view
// sizes; pass a span of at least that size (allocated once per worker and
// reused) or none, and sgm_match allocates its own.
//
// Failure modes: bad options or mismatched views throw InputError naming the
// option and what is allowed (before any pixel is touched); broken internal
// invariants throw InternalError.
// Tests: tests/stereo/sgm_test.cpp (exact shifts, SIMD identity, occlusion,
// for SGM and MGM, and the steps of sgm_match one by one, MGM's row sweep
// against a naive recursion), tests/stereo/sgm_middlebury_test.cpp
// (Middlebury Cones, Reindeer and Wood2: the defaults against OpenCV
// StereoSGBM MODE_HH; MGM on Cones), benchmarks/middlebury_eval.cpp (the
// same and the synthetic AOI, side by side).
#pragma once

#include <cstddef>
#include <cstdint>
#include <limits>
#include <span>
#include <string>

#include "tessera/core/image.hpp"

namespace tessera::stereo {

enum class SgmCost { Census, AdGradient };
enum class SimdPath { Auto, Portable, Avx2, Avx512 };
enum class SubpixelFit { Parabola, Equiangular };
// How step 2 aggregates: SGM's 1D paths or MGM's two-predecessor paths.
enum class SgmAggregation { Sgm, Mgm };

// "census" / "ad-grad"; parse_sgm_cost throws InputError naming the choices.
std::string sgm_cost_name(SgmCost c);
SgmCost parse_sgm_cost(const std::string& name);
// "sgm", "mgm"; parse throws InputError naming the choices.
std::string sgm_aggregation_name(SgmAggregation a);
SgmAggregation parse_sgm_aggregation(const std::string& name);
// "auto", "portable", "avx2", "avx512".
std::string simd_path_name(SimdPath p);
SimdPath parse_simd_path(const std::string& name);
// The path Auto resolves to in this build on this CPU.
SimdPath best_simd_path();
// True when the CPU (and the build) can run the path.
bool simd_path_supported(SimdPath p);

struct SgmOptions {
  // Disparity search range, inclusive; dmin <= dmax, |dmin|, |dmax| <= 2000.
  // In MatcherOptions::sgm, leave it at its default: the matcher's own
  // dmin/dmax (or a tile's range) is passed per call (matcher.hpp).
  int dmin = 0;
  int dmax = 63;
  SgmCost cost = SgmCost::Census;
  // Census window: odd width 3..9, odd height 3..7 (at most 63 bits).
  int census_width = 9;
  int census_height = 7;
  // 4 (horizontal and vertical), 8 (plus the diagonals) or 16 (plus the
  // knight moves, steps (+-2, +-1) and (+-1, +-2)).
  int paths = 8;
  // Mgm requires paths = 8.
  SgmAggregation aggregation = SgmAggregation::Sgm;
  // Penalties, in cost units (the matching cost lies in [0, 63]):
  // 1 <= p1 < p2 <= 1000. On the Middlebury pairs a larger P1 (14..24)
  // gives a little lower bad-2 and sub-pixel error (benchmarks/
  // middlebury_eval.cpp), but it smooths across building edges: with P1 =
  // 20 the fused DSM of the synthetic AOI pulls the LiDAR alignment 0.17 m
  // east (tests/stereo/pairwise_dsm_test.cpp allows 0.1 m).
  int p1 = 7;
  int p2 = 100;
  // g of P2(dI) = max(P1, P2 * g / (g + dI)); 0 disables; 0..255.
  double p2_gradient_scale = 32.0;
  // Input intensities mapped to 0..255 for the AD cost and the P2 adaptation.
  // NaN (default): the finite min and max of the left view (NaN and +-inf
  // are not intensities). Tiled runs must set them (the same for every tile)
  // so that tiles agree.
  double intensity_min = std::numeric_limits<double>::quiet_NaN();
  double intensity_max = std::numeric_limits<double>::quiet_NaN();
  bool subpixel = true;
  SubpixelFit subpixel_fit = SubpixelFit::Equiangular;
  // In [0, 1): 0 keeps every winner.
  double uniqueness_ratio = 0.05;
  // Left-right check threshold on integer disparities (step 4), in pixels;
  // negative disables the check.
  double lr_max_diff = 1.0;
  // Step 5, the 3 x 3 median of the disparities.
  bool median_filter = true;
  // Speckle filter: regions of at most speckle_max_size pixels (0 disables)
  // whose disparities differ by at most speckle_max_diff between neighbours.
  int speckle_max_size = 100;
  double speckle_max_diff = 1.0;
  SimdPath simd = SimdPath::Auto;

  int disparities() const { return dmax - dmin + 1; }
  // Throws InputError naming the first option out of range, its value and
  // what is allowed ("sgm option p2 = 3: must be > p1 = 7 and <= 1000").
  void validate() const;
};

// The defaults of MGM (MatcherAlgo::Mgm): aggregation = Mgm, with P1 and P2
// tuned on the Middlebury pairs (MGM's averaged terms smooth twice as much
// as SGM's per unit of penalty), the rest as SgmOptions{}.
SgmOptions mgm_default_options();

struct SgmSummary {
  i64 width = 0;        // of the left view
  i64 height = 0;
  int disparities = 0;
  int paths = 0;
  SgmAggregation aggregation = SgmAggregation::Sgm;
  SimdPath simd = SimdPath::Portable;  // the path that ran
  i64 valid = 0;                  // pixels of the output with a disparity
  i64 rejected_border = 0;        // best match outside the right view
  i64 rejected_uniqueness = 0;
  i64 rejected_lr = 0;
  i64 rejected_speckle = 0;
  i64 median_filled = 0;          // holes the median filled (counted in `valid`)
  i64 median_removed = 0;         // disparities the median removed
  i64 rejected_input = 0;         // NaN left pixel
  double seconds_cost = 0;        // census / gradients
  double seconds_aggregation = 0; // both passes incl. recomputed costs and WTA
  double seconds_total = 0;

  std::string brief() const;
};

// Bytes of scratch sgm_match needs for a left view of left_width x
// left_height pixels and a right view of right_width x right_height.
std::int64_t sgm_scratch_bytes(i64 left_width, i64 left_height, i64 right_width, i64 right_height,
                               const SgmOptions& options);

// Matches left against right. The disparity is computed over left.rect()
// and written over disparity.rect(), which must lie inside left.rect().
// right_disparity (optional, may be empty) receives the right-view
// disparity D_R(q) = p_x - q_x over its rect (inside right.rect()), NaN where
// unknown. T is std::uint8_t, std::uint16_t or float; both views of one type.
template <class T>
SgmSummary sgm_match(View<const T> left, View<const T> right, View<float> disparity,
                     const SgmOptions& options, View<float> right_disparity = {},
                     std::span<std::byte> scratch = {});

}  // namespace tessera::stereo
