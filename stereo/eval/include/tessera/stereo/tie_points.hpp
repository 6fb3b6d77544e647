// The ground truth against tie points (Patil et al. 2019, section 3.4: human
// annotators' points, mean errors 1.23 and 1.84 px there): each tie point
// (x_ref, y_ref, x_sec, y_sec) in UNRECTIFIED image coordinates is taken
// through both inverse maps into the rectified frame, p and q; its disparity
// q_x - p_x is compared with D_b at p (bilinear between the four pixels
// around p, all of which must have a value), and q_y - p_y is the
// rectification's row error at the point.
//
// The CSV: one point per line, four numbers separated by commas or white
// space; a first line that does not parse as numbers is a header; lines
// starting with '#' and empty lines are skipped.
// Failure modes: an unreadable file, a line with other than four numbers
// (named by its number), no point at all: InputError naming the file.
#pragma once

#include <nlohmann/json.hpp>

#include <filesystem>
#include <vector>

#include "tessera/stereo/rectified_pair.hpp"

namespace tessera::stereo {

struct TiePoint {
  double x_ref = 0, y_ref = 0, x_sec = 0, y_sec = 0;
};

std::vector<TiePoint> read_tie_points(const std::filesystem::path& csv);

struct TiePointCheck {
  i64 points = 0;           // read
  i64 outside = 0;          // off either image or its inverse map
  i64 without_truth = 0;    // D_b has no value around p
  std::vector<double> errors;  // |D_b(p) - (q_x - p_x)| of the others (px)
  double mean = 0, median = 0, p90 = 0, max = 0;
  double mean_abs_dy = 0;   // |q_y - p_y| over the same points
  std::vector<double> histogram_edges{0, 0.25, 0.5, 1, 2, 3, 5};
  std::vector<i64> histogram;  // counts per [edge_k, edge_k+1), the last bin open-ended
  nlohmann::json to_json() const;
};

// The points against D_b (disp_ref.tif of `tessera truth`, over pair's frame).
TiePointCheck check_tie_points(const RectifiedPair& pair, const std::filesystem::path& disp_ref,
                               const std::vector<TiePoint>& points);

}  // namespace tessera::stereo
