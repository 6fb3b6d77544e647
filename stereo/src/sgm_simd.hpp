// Internal interface between the SGM driver (sgm.cpp) and its hot loops,
// which exist once per instruction set (sgm_portable.cpp, sgm_avx2.cpp,
// sgm_avx512.cpp) and must give bit-identical results: integer arithmetic
// only, the same lane padding (kLanes) and the same tie rules everywhere.
//
// Layouts (all buffers 64-byte aligned):
//  * a cost row and a row of the summed cost S hold Dp u16 per pixel
//    (Dp = the number of disparities rounded up to kLanes); lanes d >= D
//    hold kPadCost so that they never influence the real disparities;
//  * a path buffer holds Dp path costs per pixel; the d - 1 and d + 1
//    neighbours are lane shifts in registers with 0xFFFF shifted in at the
//    ends (so they saturate and never win a min).
#pragma once

#include <cstddef>
#include <cstdint>

namespace tessera::stereo::detail {

inline constexpr int kLanes = 32;
// Larger than cost_max + 2 * P2 (P2 <= 1000), so padded lanes never win a
// min against a real lane, and small enough that 16 paths of it fit in u16.
inline constexpr std::uint16_t kPadCost = 3072;

struct CensusCostArgs {
  int width = 0;                       // pixels in the row
  int dp = 0;                          // padded disparities
  const std::uint64_t* left = nullptr; // census of the row, width entries
  // Census of the right row at index i = x + d (width + dp entries).
  const std::uint64_t* right = nullptr;
  // Lower bound of the cost at index i (0, or cost_max where the right pixel
  // does not exist), width + dp entries.
  const std::uint16_t* floor = nullptr;
  std::uint16_t* cost = nullptr;       // width * dp
};

struct AggregateArgs {
  int width = 0;
  int dp = 0;
  int dir = 1;                  // +1: left-to-right, rows top-down; -1: mirrored
  bool accumulate = false;      // S += paths (second pass) instead of S = paths
  const std::uint16_t* cost = nullptr;        // width * dp
  const std::uint8_t* intensity = nullptr;    // this row, width
  const std::uint8_t* intensity_prev = nullptr;  // previous row of the pass, or null (first row)
  std::uint16_t p1 = 0;
  const std::uint16_t* p2_table = nullptr;    // 256 entries: P2 by |dI|
  // Row-to-row paths k = 0 (from x - dir), 1 (from x), 2 (from x + dir),
  // one row each (width * dp), updated in place; with 4 paths only k = 1.
  std::uint16_t* path[3] = {nullptr, nullptr, nullptr};
  std::uint16_t* path_min[3] = {nullptr, nullptr, nullptr};  // width each
  std::uint16_t* diag_saved[2] = {nullptr, nullptr};         // dp each (k = 0)
  std::uint16_t* horizontal[2] = {nullptr, nullptr};         // dp each
  const std::uint16_t* zero = nullptr;                       // dp zeros
  // First pass: the row of S (written with streaming stores). Second pass:
  // sum = sum_in + the paths, sum being a row buffer that stays in cache.
  std::uint16_t* sum = nullptr;                              // width * dp, 64-byte aligned
  const std::uint16_t* sum_in = nullptr;                     // width * dp (second pass)
};

struct WtaArgs {
  int width = 0;
  int dp = 0;
  std::uint16_t* sum = nullptr;        // width * dp; restored on return
  // Per pixel: first d with the least S, that S, the least S outside
  // best-1..best+1 (0xFFFF if none) and S(best-1), S(best+1) (0xFFFF if none).
  std::uint16_t* best = nullptr;
  std::uint16_t* best_cost = nullptr;
  std::uint16_t* second_cost = nullptr;
  std::uint16_t* cost_below = nullptr;
  std::uint16_t* cost_above = nullptr;
  // Right view, index i = x + d: least S seen and its d (the first x in
  // increasing x wins ties); width + dp entries, initialised by the caller.
  std::uint16_t* right_min = nullptr;
  std::uint16_t* right_best = nullptr;
};

using CensusCostFn = void (*)(const CensusCostArgs&);
using AggregateFn = void (*)(const AggregateArgs&);
using WtaFn = void (*)(const WtaArgs&);

struct SgmKernels {
  CensusCostFn census_cost;
  AggregateFn aggregate8;  // 4 paths per pass (horizontal, 2 diagonals, vertical)
  AggregateFn aggregate4;  // 2 paths per pass (horizontal, vertical)
  WtaFn wta;
};

const SgmKernels& portable_kernels();
const SgmKernels& avx2_kernels();
const SgmKernels& avx512_kernels();

}  // namespace tessera::stereo::detail
