// Building masks in every view of a rectified pair (DESIGN.md section 5,
// step 11): the buildings of the aligned LiDAR (stereo/dsm's
// classify_buildings, or a user's raster that replaces it), carried into the
// rectified reference and secondary and into both unrectified chips along
// the same rays as the ground truth (ground_truth.hpp): a pixel is building
// when the LiDAR point its ray meets is a building cell. So each view's mask
// is what that view sees (a roof displaced by its parallax, a wall's
// occluded ground not marked), not a projection of footprints.
//
// Files in out_dir, each published atomically:
//   building_mask.tif     UInt8 on the LiDAR's grid, 1 building / 0 not (georeferenced);
//   mask_ref.tif, mask_sec.tif  UInt8 over the rectified frame, 255 building / 0 not;
//   mask_ref_image.tif, mask_sec_image.tif  the same over the unrectified images;
//   masks.json            the counts (MaskSummary::to_json).
// Conventions: rectified_pair.hpp's; pixels whose ray meets no LiDAR surface
// are 0.
// Failure modes: invalid options, a LiDAR or user mask that is not on a UTM
// grid, a user mask on another grid than the LiDAR's (resample it first), maps of
// the wrong size: InputError naming the file or option.
#pragma once

#include <nlohmann/json.hpp>

#include <filesystem>
#include <string>

#include "tessera/core/stream.hpp"
#include "tessera/geometry/raycast.hpp"
#include "tessera/stereo/building_mask.hpp"
#include "tessera/stereo/ground_truth.hpp"
#include "tessera/stereo/rectified_pair.hpp"

namespace tessera::stereo {

struct MaskOptions {
  BuildingMaskOptions buildings;     // the classification of the LiDAR
  std::filesystem::path user_mask;   // optional: a raster on the LiDAR's grid, nonzero = building, used instead
  geometry::GapFillOptions gaps;     // as the ground truth bridges them
  double height_margin_m = 1.0;
  StreamOptions stream;
  void validate() const;             // throws InputError naming the option
};

struct MaskSummary {
  bool user_mask = false;
  i64 lidar_cells = 0, lidar_buildings = 0;
  // Per view: pixels whose ray met the LiDAR, and of them building.
  i64 ref_pixels = 0, ref_buildings = 0, sec_pixels = 0, sec_buildings = 0;
  i64 ref_image_pixels = 0, ref_image_buildings = 0, sec_image_pixels = 0, sec_image_buildings = 0;
  double seconds = 0;
  nlohmann::json to_json() const;
  std::string brief() const;
};

MaskSummary write_masks(const RectifiedPair& pair, const std::filesystem::path& lidar,
                        const std::filesystem::path& out_dir, const MaskOptions& options);

// write_ground_truth (ground_truth.hpp) and write_masks into one folder in
// one pass: the LiDAR bridged once, and the rectified views' masks made by
// the ground truth's own rays, so four passes of rays instead of six. The
// files are theirs, byte for byte (the JSON timings aside). The two must
// bridge the LiDAR alike (gaps, height_margin_m): InputError otherwise.
struct TruthAndMasks {
  GroundTruthSummary truth;
  MaskSummary masks;
};
TruthAndMasks write_truth_and_masks(const RectifiedPair& pair, const std::filesystem::path& lidar,
                                    const std::filesystem::path& out_dir, const GroundTruthOptions& truth_options,
                                    const MaskOptions& mask_options);

}  // namespace tessera::stereo
