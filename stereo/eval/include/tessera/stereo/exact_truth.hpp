// The ground truth of a rectified pair against exact correspondences: the
// synthetic AOI records, for every pixel of every image, the world point
// (E, N, h) its ray met (truth/points_<id>.tif, tessera synth), so the true
// disparity of a rectified reference pixel p is known exactly:
//   p -> reference map -> unrectified (x, y) -> world point P (bilinear in
//   the points raster, where the four pixels lie on one surface, within
//   surface_tolerance_m) -> the secondary's TRUE RPC (without the injected
//   bias) -> q_image; P is seen there (not occluded) when the secondary's
//   own point at q_image is P within surface_tolerance_m -> the secondary's
//   inverse map -> q;  D_exact(p) = q_x - p_x.
// The ground truth D_b is compared on those pixels: |D_b - D_exact|, holes
// (no D_b where D_exact exists) counted as errors in the shares within 0.5
// and 1 px; split out on roofs when the AOI's label raster is given.
//
// Memory: the rectified frame is walked in tiles (tile x tile pixels); per
// tile only the windows of the maps, the points rasters and the ground
// truth it touches are read, so memory is set by the tile, not the AOI.
// Quantiles come from a histogram of 0.001 px bins up to 20 px (larger
// errors in the last bin).
//
// Failure modes: unreadable or mismatched rasters throw InputError naming
// the file.
#pragma once

#include <nlohmann/json.hpp>

#include <array>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "tessera/core/image.hpp"
#include "tessera/geometry/rpc.hpp"
#include "tessera/stereo/rectified_pair.hpp"

namespace tessera::stereo {

struct ExactTruthOptions {
  double surface_tolerance_m = 0.1;
  i64 tile = 256;
  std::filesystem::path labels;  // optional: the AOI's label raster (LAS codes; 6 = building) on a UTM grid
  // Optional outputs over the rectified frame (empty: none; else of rect
  // {0, 0, pair.width, pair.height}, InputError otherwise): D_exact of every
  // pixel with an exact correspondence (NaN elsewhere), and 1 where that
  // pixel's world point lies on a roof (needs labels; 0 elsewhere). The
  // views cost a frame of memory: for evaluations that score matchers
  // against D_exact (benchmarks/middlebury_eval.cpp --synthetic).
  View<float> exact_disparity;
  View<std::uint8_t> on_roof;
};

struct ExactTruthComparison {
  i64 exact = 0;       // rectified reference pixels with an exact, non-occluded correspondence
  i64 with_truth = 0;  // ... of which the ground truth has a value
  i64 within_half = 0, within_one = 0;  // ... |D_b - D_exact| <= 0.5 / 1 px
  double mean_abs_px = 0, median_abs_px = 0, p95_abs_px = 0, max_abs_px = 0;
  i64 roofs = 0;        // compared pixels on buildings (with labels)
  double roofs_mean_abs_px = 0;
  std::vector<i64> histogram;  // 0.001 px bins of |D_b - D_exact|
  // Shares of `exact` (holes as errors).
  double share_within_one() const { return exact > 0 ? double(within_one) / double(exact) : 0.0; }
  double share_within_half() const { return exact > 0 ? double(within_half) / double(exact) : 0.0; }
  nlohmann::json to_json() const;
};

// What the comparison needs of a synthetic AOI's truth.json: the UTM zone
// of the points rasters and each image's true RPC (images[].true_rpc).
struct SyntheticTruth {
  int utm_epsg = 0;
  std::map<std::string, geometry::RpcModel> true_rpcs;  // by image id
  const geometry::RpcModel& true_rpc(const std::string& id) const;  // InputError naming the id if absent
};
SyntheticTruth read_synthetic_truth(const std::filesystem::path& truth_json);

ExactTruthComparison compare_with_exact_truth(const RectifiedPair& pair, const std::filesystem::path& disp_ref,
                                              const std::filesystem::path& ref_points,
                                              const std::filesystem::path& sec_points,
                                              const geometry::RpcModel& sec_true_rpc, int utm_epsg,
                                              const ExactTruthOptions& options = {});

}  // namespace tessera::stereo
