// The benchmark dataset (DESIGN.md section 5, step 13; Patil et al. 2019,
// section 4): per pair, the stereo-rectified chips, the ground-truth
// disparities both ways, the building masks, the maps, and the metadata a
// benchmark user filters and bins by; dataset-level tables; a README that
// states every convention.
//
// Inputs per pair: a `tessera rectify` folder (pair.json, tiles.json,
// rect_eval.json, the chips and maps) and a truth folder holding
// `tessera truth`'s files (truth.json, disp_ref.tif, disp_sec.tif) and, when
// `tessera masks` wrote there too, its masks (masks.json, mask_ref.tif,
// mask_sec.tif). Each image's .IMD (beside the image pair.json names, same
// stem) gives acquisition times and sun angles; without one those are null
// and the satellite angles come from the RPC.
//
// Layout of out_dir (every file published atomically):
//   README.md, pairs.json (the pairs' meta.json, an array), pairs.csv;
//   <pair id>/ref.tif, sec.tif        rectified chips, UInt16 (the images' bit
//                                     depth; 0 where nothing maps);
//   <pair id>/disp_ref.tif, disp_sec.tif  D_b and D_m, float32, NaN invalid;
//   <pair id>/disp_ref.pfm, disp_sec.pfm  the same as PFM (little endian,
//                                     rows bottom to top as PFM stores them, NaN invalid);
//   <pair id>/disp_ref_kitti.png ...  with kitti_png: 16-bit PNG, value =
//                                     256 (D - kitti_offset_px), 0 invalid;
//   <pair id>/mask_ref.png, mask_sec.png  building masks, 0 / 255;
//   <pair id>/ref_map.tif ... sec_invmap.tif  the rectification's maps;
//   <pair id>/meta.json.
// Pair ids: "<reference stem>_<secondary stem>".
// Conventions (README.md states them): D = x_sec - x_ref in both disparity
// maps, pixel centres at integers, top-left pixel centre (0, 0).
// Failure modes: a folder without the files above is an InputError naming
// the folder and the missing file; two pairs with one id are an InputError.
#pragma once

#include <nlohmann/json.hpp>

#include <filesystem>
#include <string>
#include <vector>

namespace tessera::stereo {

struct DatasetPair {
  std::filesystem::path rect_dir, truth_dir;
};

struct DatasetOptions {
  bool kitti_png = false;
  // The rectified chips as float32 (reflectance images: `tessera toa`, the
  // run's toa stage), NaN where nothing maps; else UInt16 (DN), 0 there.
  bool float_pixels = false;
  int threads = 1;  // GeoTIFF compression threads
};

struct DatasetSummary {
  std::vector<std::string> pair_ids;
  nlohmann::json pairs = nlohmann::json::array();  // pairs.json
  double seconds = 0;
};

DatasetSummary export_dataset(const std::vector<DatasetPair>& pairs, const std::filesystem::path& out_dir,
                              const DatasetOptions& options);

}  // namespace tessera::stereo
