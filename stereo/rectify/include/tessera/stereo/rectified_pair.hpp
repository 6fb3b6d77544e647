// A `tessera rectify` output folder as the later stages read it: which images
// and RPCs were rectified, over which heights, and where the maps are.
//
// rectify_pair() writes DIR/pair.json beside the rasters (rectify.hpp lists
// them); read_rectified_pair() reads it back with the per-tile homographies
// of DIR/tiles.json, so that a stage given only the folder (tessera dsm,
// tessera truth) has everything: the RPCs are stored in full in pair.json
// (GDAL's RPC-domain keys, 17 significant digits), not as a path to an image
// whose sidecar might change, so a folder rectified with bias-corrected RPCs
// keeps them.
//
// pair.json:
//   {"format": "tessera-rectified-pair", "version": 1,
//    "reference": {"image": PATH, "width": W, "height": H, "rpc": {KEY: VALUE, ...}},
//    "secondary": {...},
//    "height_range_m": [MIN, MAX],          the heights the pair was rectified for
//    "rectified_size": [W, H],
//    "files": {"ref_rect": "ref_rect.tif", "sec_rect": ..., "ref_map": ..., "sec_map": ...,
//              "ref_invmap": ..., "sec_invmap": ...},
//    "convention": ...}
//
// Conventions: as rectify.hpp (pixel centres at integers; maps are 2-band
// float32 x/y, NaN where nothing maps; D = x_sec - x_ref).
// Failure modes: a folder without pair.json or tiles.json, unparsable JSON, a
// missing key or an invalid RPC is an InputError naming the file and what is
// missing (with the hint to rerun `tessera rectify` for folders written
// before pair.json existed).
#pragma once

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <string>
#include <vector>

#include "tessera/core/rect.hpp"
#include "tessera/geometry/rpc.hpp"

namespace tessera::stereo {

// One image of a rectified pair.
struct PairImage {
  std::filesystem::path image;  // as given to rectify (for the record; not reopened for its RPC)
  i64 width = 0, height = 0;    // of the unrectified image
  geometry::RpcModel rpc;       // in the unrectified image's pixel frame
};

// A rectification tile's homographies (unrectified -> rectified frame).
struct PairTile {
  Rect core;  // in the unrectified reference
  Eigen::Matrix3d H1 = Eigen::Matrix3d::Identity(), H2 = Eigen::Matrix3d::Identity();
};

struct RectifiedPair {
  std::filesystem::path dir;
  PairImage reference, secondary;
  double height_min = 0, height_max = 0;
  i64 width = 0, height = 0;      // the rectified frame
  std::vector<PairTile> tiles;    // from tiles.json

  std::filesystem::path ref_rect() const { return dir / "ref_rect.tif"; }
  std::filesystem::path sec_rect() const { return dir / "sec_rect.tif"; }
  std::filesystem::path ref_map() const { return dir / "ref_map.tif"; }
  std::filesystem::path sec_map() const { return dir / "sec_map.tif"; }
  std::filesystem::path ref_invmap() const { return dir / "ref_invmap.tif"; }
  std::filesystem::path sec_invmap() const { return dir / "sec_invmap.tif"; }

  // The rectified position of unrectified reference pixel (x, y) by the
  // homography H1 of the tile whose core is nearest (the stitched maps
  // average neighbouring tiles, so this is within the tiles' disagreement,
  // rect_eval.json's max_tile_disagreement_px, of the maps).
  Eigen::Vector2d reference_to_rectified(double x, double y) const;
};

// pair.json's content for a pair rectified into `width` x `height`.
nlohmann::json pair_manifest(const PairImage& reference, const PairImage& secondary, double height_min,
                             double height_max, i64 width, i64 height);

// Reads DIR/pair.json and DIR/tiles.json (see the header comment).
RectifiedPair read_rectified_pair(const std::filesystem::path& dir);

// A JSON file of the pipeline's folders (pair.json, truth.json, pairs.json,
// ...): InputError "<path>: missing or unreadable<hint>" or "<path>: not
// valid JSON (...)". `hint` is appended to the first (e.g. which command
// writes the file).
nlohmann::json read_json_file(const std::filesystem::path& path, const std::string& hint = "");

// An RPC as a JSON object of its RPC-domain items and back; `source` names
// where the object came from in errors.
nlohmann::json rpc_to_json(const geometry::RpcModel& rpc);
geometry::RpcModel rpc_from_json(const nlohmann::json& j, const std::string& source);

}  // namespace tessera::stereo
