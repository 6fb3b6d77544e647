// Internal interface between the SGM driver (sgm.cpp) and its hot loops,
// which exist once per instruction set (sgm_portable.cpp, sgm_avx2.cpp,
// sgm_avx512.cpp; the shared loops are in sgm_rows.inc) and must give
// bit-identical results: integer arithmetic only, the same lane padding
// (kLanes) and the same tie rules everywhere.
//
// Layouts (all buffers 64-byte aligned):
//  * a cost row and a row of the summed cost S hold Dp u16 per pixel
//    (Dp = the number of disparities rounded up to kLanes); lanes d >= D
//    hold kPadCost so that they never influence the real disparities;
//  * a path buffer holds Dp path costs per pixel for one row; the d - 1 and
//    d + 1 neighbours are lane shifts in registers with 0xFFFF shifted in at
//    the ends (so they saturate and never win a min);
//  * the census of a row is split in 16-bit planes (plane k = bits 16k ..
//    16k + 15 of the census string), so that one vector holds the plane of
//    kLanes consecutive right pixels and popcounts run on 16-bit lanes.
#pragma once

#include <cstddef>
#include <cstdint>

namespace tessera::stereo::detail {

inline constexpr int kLanes = 32;
// Larger than cost_max + 2 * P2 (P2 <= 1000), so padded lanes never win a
// min against a real lane, and small enough that 16 paths of it fit in u16.
inline constexpr std::uint16_t kPadCost = 3072;
// Census strings have at most 63 bits: 4 planes of 16.
inline constexpr int kMaxCensusPlanes = 4;
// Row-to-row paths per pass: 1 (4 paths), 3 (8 paths) or 7 (16 paths).
inline constexpr int kMaxRowPaths = 7;

struct CensusCostArgs {
  int width = 0;                       // pixels in the row
  int dp = 0;                          // padded disparities
  int disparities = 0;                 // D <= dp
  int planes = 0;                      // 1..kMaxCensusPlanes
  // Census planes of the left row (width entries each) and of the right row
  // at index i = x + d (width + dp entries each).
  const std::uint16_t* left[kMaxCensusPlanes] = {};
  const std::uint16_t* right[kMaxCensusPlanes] = {};
  // Lower bound of the cost at index i (0, or cost_max where the right pixel
  // does not exist), width + dp entries.
  const std::uint16_t* floor = nullptr;
  const std::uint8_t* left_valid = nullptr;  // width; 0: the pixel costs cost_max everywhere
  std::uint16_t cost_max = 0;
  const std::uint16_t* lane_pad = nullptr;  // dp: 0 for d < D, kPadCost for d >= D
  std::uint16_t* cost = nullptr;       // width * dp
};

// The row-to-row paths of a pass (the horizontal path is the other one):
// the predecessor of (x, y) is (x - dx * dir, y - ry * dir), dir = +1 in the
// top-down pass and -1 in the bottom-up one, so the two passes together
// cover every direction and its opposite. 16 paths add Hirschmuller's
// knight-move directions (steps of 1 and 2 pixels). Index: 0 (4 paths),
// 1 (8 paths), 2 (16 paths).
inline constexpr int kRowPathCount[3] = {1, 3, 7};
inline constexpr int kRowDx[3][kMaxRowPaths] = {{0}, {1, 0, -1}, {1, 0, -1, 2, -2, 1, -1}};
inline constexpr int kRowDy[3][kMaxRowPaths] = {{1}, {1, 1, 1}, {1, 1, 1, 1, 1, 2, 2}};

// A row-to-row path of a pass: the predecessor of pixel x of this row is
// pixel x - dx * dir of the row `ry` rows back in pass order. The buffer is
// updated in place: it holds that earlier row for the pixels this sweep has
// not reached yet and this row for the others. Path buffers and rings have
// a stride of dp per pixel (the d - 1 and d + 1 neighbours are lane shifts
// in registers). A path buffer also has kPadPixels slots before pixel 0
// and after the last pixel whose lanes hold zeros (never written): the
// predecessor of a path that starts afresh at the row's ends. The driver
// zeroes every slot before each pass (the first rows of a pass start afresh
// too).
inline constexpr int kPadPixels = 2;  // the largest |dx|

struct RowPath {
  std::uint16_t* path = nullptr;              // lane 0 of pixel 0; width * stride
  std::uint16_t* path_min = nullptr;          // width: min over d of each pixel's path costs
  // Normalized intensity of the predecessor row, or null when it does not
  // exist (the first ry rows of a pass): the path then starts afresh.
  const std::uint8_t* intensity_prev = nullptr;
  // dx > 0 only: (dx + 1) slots of `stride`, the old values of the last
  // dx + 1 pixels (their predecessor values are overwritten before they are read).
  std::uint16_t* ring = nullptr;
  // Scratch, width each, filled per row: the predecessor's min over d, and
  // that min + P2 (saturated), by pixel.
  std::uint16_t* pred_min = nullptr;
  std::uint16_t* pred_min_p2 = nullptr;
};

struct AggregateArgs {
  int width = 0;
  int dp = 0;
  int dir = 1;                  // +1: left-to-right, rows top-down; -1: mirrored
  bool accumulate = false;      // S += paths (second pass) instead of S = paths
  const std::uint16_t* cost = nullptr;        // width * dp
  const std::uint8_t* intensity = nullptr;    // this row, width
  std::uint16_t p1 = 0;
  const std::uint16_t* p2_table = nullptr;    // 256 entries: P2 by |dI|
  std::uint16_t* h_p2 = nullptr;              // scratch, width: the horizontal path's P2 by pixel
  int stride = 0;                             // of path buffers and rings: dp
  RowPath rows[kMaxRowPaths];                 // kRowPathCount[set] entries
  std::uint16_t* horizontal[2] = {nullptr, nullptr};         // dp each
  // dp zeros: the predecessor of a horizontal path that starts afresh.
  const std::uint16_t* zero = nullptr;
  // First pass: the row of S. Second pass: sum = sum_in + the paths, sum
  // being a row buffer that stays in cache.
  std::uint16_t* sum = nullptr;                              // width * dp, 64-byte aligned
  const std::uint16_t* sum_in = nullptr;                     // width * dp (second pass)
  // Scratch, dp: the partial sum of a pixel's paths when the ISA sweeps
  // them in more than one group (V::kSweepGroup in sgm_rows.inc).
  std::uint16_t* partial = nullptr;
};

// MGM (Facciolo, de Franchis, Meinhardt 2015): each path's cost at p is
// C(p, d) plus the mean of the SGM terms of TWO predecessors of p along the
// same path's costs, so that a path gathers a 2D cone of the image instead
// of a line. Per pass 4 paths, each with two predecessor steps (dx, dy) in
// the pass's own frame (mirrored by dir as kRowDx): dy = 1 is the previous
// row at x - dx * dir (dx in -1..1), dy = 0 is the previous pixel of the
// sweep (dx = 1). These are the four causal neighbours of a top-down,
// left-to-right sweep (left 0 deg, upper-left 45, up 90, upper-right 135),
// paired so that each path keeps its SGM step and every 45-degree sector of
// the causal half-plane lies in exactly two cones: {0, 45}, {45, 135},
// {90, 0}, {135, 90} (the paper's r-perpendicular pairs {0, 90} and {45,
// 135}; the other two perpendiculars, right and lower neighbours, are not
// computed yet in this sweep, and repeating a pair would give a path equal
// to another).
inline constexpr int kMgmPaths = 4;
struct MgmStep {
  int dx = 0, dy = 0;
};
inline constexpr MgmStep kMgmSteps[kMgmPaths][2] = {
    {{1, 0}, {1, 1}}, {{1, 1}, {-1, 1}}, {{0, 1}, {1, 0}}, {{-1, 1}, {0, 1}}};

// One MGM path of a pass: its row buffer (updated in place as RowPath's;
// it holds each pixel's neighbour term min(L(d), L(d -+ 1) + P1), see
// mgm_rows.inc),
// the min over d of each pixel's costs (the previous row until the sweep
// passes the pixel), two ring slots for a predecessor at dx = 1 of the
// previous row (overwritten before it is read), and per row-predecessor j
// the predecessor's min and min + P2 by pixel (filled before each sweep).
struct MgmPath {
  std::uint16_t* path = nullptr;      // lane 0 of pixel 0; width * stride
  std::uint16_t* path_min = nullptr;  // width
  std::uint16_t* ring = nullptr;      // 2 * stride
  std::uint16_t* pred_min[2] = {nullptr, nullptr};     // width each
  std::uint16_t* pred_min_p2[2] = {nullptr, nullptr};  // width each
};

// The arguments of one row of an MGM pass (see AggregateArgs for the shared
// fields). A predecessor outside the view (or the previous row of the
// pass's first row) is replaced by the path's other predecessor, so that a
// path along the border is SGM's 1D path; with neither, the path starts
// afresh (L = C).
struct MgmArgs {
  int width = 0;
  int dp = 0;
  int dir = 1;
  bool accumulate = false;
  const std::uint16_t* cost = nullptr;        // width * dp
  const std::uint8_t* intensity = nullptr;    // this row, width
  const std::uint8_t* intensity_prev = nullptr;  // the previous row of the pass; null for its first row
  std::uint16_t p1 = 0;
  const std::uint16_t* p2_table = nullptr;    // 256 entries: P2 by |dI|
  std::uint16_t* h_p2 = nullptr;              // scratch, width: P2 towards the previous pixel of the sweep
  int stride = 0;                             // dp
  MgmPath paths[kMgmPaths];
  const std::uint16_t* zero = nullptr;        // dp zeros
  std::uint16_t* sum = nullptr;               // as AggregateArgs
  const std::uint16_t* sum_in = nullptr;
};

// Rejections counted by the winner-takes-all of a row (added to).
struct WtaCounts {
  std::int64_t input = 0;       // invalid left pixel
  std::int64_t border = 0;      // best match outside the right view or on an invalid right pixel
  std::int64_t uniqueness = 0;
  std::int64_t lr = 0;          // left-right check
};

// Winner-takes-all of one row of S and the per-row checks (steps 3 and 4 of
// sgm.hpp): the disparities of the row in both views, as floats.
struct WtaArgs {
  int width = 0;
  int dp = 0;
  int disparities = 0;                 // D <= dp
  int dmin = 0;
  const std::uint16_t* sum = nullptr;  // width * dp
  const std::uint8_t* left_valid = nullptr;  // width
  // Index i = x + d of the row, width + dp entries: the right pixel exists
  // for right_begin <= i < right_end; right_floor[i] is 0 where it exists
  // and is valid (the cost floor of CensusCostArgs, nonzero elsewhere).
  int right_begin = 0;
  int right_end = 0;
  const std::uint16_t* right_floor = nullptr;
  bool subpixel = false;
  bool equiangular = false;            // SubpixelFit::Equiangular, else Parabola
  double unique_factor = 1;            // 1 - uniqueness_ratio
  double lr_max_diff = -1;             // negative: no left-right check
  // Per pixel: first d with the least S, that S, the least S outside
  // best-1..best+1 (0xFFFF if none) and S(best-1), S(best+1) (0xFFFF if none).
  std::uint16_t* best = nullptr;
  std::uint16_t* best_cost = nullptr;
  std::uint16_t* second_cost = nullptr;
  std::uint16_t* cost_below = nullptr;
  std::uint16_t* cost_above = nullptr;
  // Right view, index i = x + d: least S over the left pixels x and its d
  // (the first x in increasing x wins ties; 0xFFFF, 0xFFFF when no
  // candidate); width + dp entries, all written.
  std::uint16_t* right_min = nullptr;
  std::uint16_t* right_best = nullptr;
  // Scratch: dp entries each (the sliding window of right candidates);
  // width + dp each (per index: the left validity of the winner and its
  // diagonal neighbours in S); width (right_floor at each pixel's match).
  std::uint16_t* window_min = nullptr;
  std::uint16_t* window_best = nullptr;
  std::uint8_t* winner_valid = nullptr;
  std::uint16_t* right_below = nullptr;
  std::uint16_t* right_above = nullptr;
  std::uint16_t* match_floor = nullptr;
  // Results: the disparity of each left pixel (width) and D_R of each
  // index (width + dp), NaN where invalid; the rejections.
  float* disparity = nullptr;
  float* right_disparity = nullptr;
  WtaCounts* counts = nullptr;
};

using CensusCostFn = void (*)(const CensusCostArgs&);
// The census planes of one row of n pixels from the ch rows around it:
// rows + dy * padded_width + rw + x is pixel x of row y + dy - ch / 2 (edges
// replicated, rw = cw / 2 pixels on each side). Window offset j (row-major,
// centre skipped) is bit 15 - (j % 16) of plane j / 16 when that plane is
// full, i.e. each offset shifts the bit "neighbour < centre" in at the
// bottom; planes[k] is the row of plane k.
template <class T>
using CensusRowFn = void (*)(const T* rows, std::size_t padded_width, int cw, int ch, int n,
                             std::uint16_t* const* planes);
using AggregateFn = void (*)(const AggregateArgs&);
using MgmFn = void (*)(const MgmArgs&);
using WtaFn = void (*)(const WtaArgs&);
// Normalized intensity (0..255, lround((v - lo) * scale) clamped, 0 for
// t >= 2^63 as lround's overflow gave) and validity (not NaN) of n floats.
using NormalizeFn = void (*)(const float* in, int n, double lo, double scale, std::uint8_t* intensity,
                             std::uint8_t* valid);
// 16 * disparity rounded half away from zero as short (|16 D| < 2^15), or
// `invalid` for NaN, for n pixels (the input of cv::filterSpeckles).
using FixedPointFn = void (*)(const float* disparity, std::size_t n, short invalid, short* out);

struct SgmKernels {
  CensusCostFn census_cost;
  // By path set (4, 8, 16 paths) and pass (first: S = paths, second: S += paths).
  AggregateFn aggregate[3][2];
  WtaFn wta;
  // The census transform's inner loop by pixel type.
  CensusRowFn<std::uint8_t> census_row_u8;
  CensusRowFn<std::uint16_t> census_row_u16;
  CensusRowFn<float> census_row_f32;
  NormalizeFn normalize_f32;
  FixedPointFn disparity_fixed_point;
  // MGM's row sweep by pass (first: S = paths, second: S += paths).
  MgmFn mgm[2];
};

const SgmKernels& portable_kernels();
const SgmKernels& avx2_kernels();
const SgmKernels& avx512_kernels();

}  // namespace tessera::stereo::detail
