// Scores of a disparity map against ground truth, as the field measures them
// (Middlebury's and KITTI's conventions; Patil et al. 2019, section 4):
//
//   the evaluated pixels are those with a ground-truth disparity (after the
//   LRRL check: a match exists in the other image);
//   a hole (no disparity) counts as an error in bad-t, and density is
//   reported beside it;
//   bad-t = (holes + pixels with |D - D_truth| > t) / evaluated pixels;
//   density = pixels with a disparity / evaluated pixels;
//   MAE = mean |D - D_truth| over the pixels with a disparity (the holes
//   cannot enter a mean).
// Everything is reported overall and inside the building mask (mask value
// nonzero) when one is given.
//
// Conventions: D = x_sec - x_ref (DESIGN.md section 3); a submission in the
// opposite convention (x_ref - x_sec, as Middlebury and KITTI store
// positive disparities for a left reference) is read with sign = -1. NaN or
// infinite disparities are holes; so are values at or below
// `invalid_at_or_below` when one is set (e.g. 0 for KITTI PNGs).
// Streaming: a kernel over the frame; the counts are exact integers and the
// sums are folded in tile order, so the scores do not depend on tiles or
// threads.
// Failure modes: rasters of different sizes, a non-finite sign, are
// InputErrors naming the rasters.
#pragma once

#include <nlohmann/json.hpp>

#include <optional>

#include "tessera/core/raster_source.hpp"
#include "tessera/core/stream.hpp"

namespace tessera::stereo {

struct DisparityScores {
  i64 evaluated = 0;   // pixels with ground truth
  i64 valid = 0;       // ... of which the map has a disparity
  i64 over_1 = 0, over_2 = 0;  // ... of which |D - D_truth| > 1, > 2 px
  double sum_abs = 0;  // of |D - D_truth| over the valid pixels
  void operator+=(const DisparityScores& o);
  double density() const;
  double bad(double t) const;  // t = 1 or 2: (holes + over_t) / evaluated
  double mae() const;
  nlohmann::json to_json() const;
};

struct DisparityEvaluation {
  DisparityScores all, buildings;
  bool has_mask = false;
  StreamSummary stream;
  nlohmann::json to_json() const;
};

struct DisparityEvalOptions {
  double sign = 1;                             // -1: the map holds x_ref - x_sec
  std::optional<double> invalid_at_or_below;   // values at or below are holes
  StreamOptions stream;
};

// `disparity` and `truth` (1 band each, same size; truth NaN where there is
// none), `mask` optional (same size, nonzero = building).
DisparityEvaluation evaluate_disparity(const RasterSource& disparity, const RasterSource& truth,
                                       const RasterSource* mask, const DisparityEvalOptions& options);

// The paper's time-difference bins (figure 10): "<25", "25-100", "100-250",
// ">250" days (a bin's lower bound included).
const char* time_difference_bin(double days);

}  // namespace tessera::stereo
