#include "tessera/stereo/rectified_pair.hpp"

#include <algorithm>
#include <fstream>
#include <limits>

#include "tessera/core/error.hpp"

namespace tessera::stereo {

namespace fs = std::filesystem;
using nlohmann::json;

json rpc_to_json(const geometry::RpcModel& rpc) {
  json j = json::object();
  for (const auto& [k, v] : geometry::rpc_to_metadata(rpc)) j[k] = v;
  return j;
}

geometry::RpcModel rpc_from_json(const json& j, const std::string& source) {
  if (!j.is_object()) fail_input(source, ": the RPC must be a JSON object of RPC-domain keys");
  Metadata md;
  for (const auto& [k, v] : j.items()) {
    if (!v.is_string()) fail_input(source, ": RPC key ", k, " must be a string");
    md.emplace_back(k, v.get<std::string>());
  }
  return geometry::rpc_from_metadata(md, source);
}

namespace {

json image_json(const PairImage& image) {
  return {{"image", image.image.string()}, {"width", image.width}, {"height", image.height},
          {"rpc", rpc_to_json(image.rpc)}};
}

// j[key] of an object, or an InputError naming the file and the key.
const json& member(const json& j, const char* key, const fs::path& path) {
  if (!j.is_object() || !j.contains(key)) fail_input(path.string(), ": missing \"", key, "\"");
  return j.at(key);
}

template <class T>
T number(const json& j, const char* key, const fs::path& path) {
  const json& v = member(j, key, path);
  if (!v.is_number()) fail_input(path.string(), ": \"", key, "\" must be a number");
  return v.get<T>();
}

PairImage image_from_json(const json& j, const char* which, const fs::path& path) {
  const json& o = member(j, which, path);
  PairImage image;
  image.image = member(o, "image", path).get<std::string>();
  image.width = number<i64>(o, "width", path);
  image.height = number<i64>(o, "height", path);
  if (image.width < 1 || image.height < 1) fail_input(path.string(), ": ", which, " size must be positive");
  image.rpc = rpc_from_json(member(o, "rpc", path), path.string() + " (" + which + " RPC)");
  return image;
}

Eigen::Matrix3d matrix_from_json(const json& j, const fs::path& path) {
  Eigen::Matrix3d m;
  if (!j.is_array() || j.size() != 3) fail_input(path.string(), ": a homography must be 3 rows of 3 numbers");
  for (int r = 0; r < 3; ++r) {
    if (!j[r].is_array() || j[r].size() != 3) fail_input(path.string(), ": a homography must be 3 rows of 3 numbers");
    for (int c = 0; c < 3; ++c) m(r, c) = j[r][c].get<double>();
  }
  return m;
}

}  // namespace

json read_json_file(const fs::path& path, const std::string& hint) {
  std::ifstream in(path);
  if (!in) fail_input(path.string(), ": missing or unreadable", hint);
  try {
    return json::parse(in);
  } catch (const json::exception& e) {
    fail_input(path.string(), ": not valid JSON (", printable(e.what(), 200), ")");
  }
  return {};
}

json pair_manifest(const PairImage& reference, const PairImage& secondary, double height_min, double height_max,
                   i64 width, i64 height) {
  return {{"format", "tessera-rectified-pair"},
          {"version", 1},
          {"reference", image_json(reference)},
          {"secondary", image_json(secondary)},
          {"height_range_m", {height_min, height_max}},
          {"rectified_size", {width, height}},
          {"files", {{"ref_rect", "ref_rect.tif"}, {"sec_rect", "sec_rect.tif"}, {"ref_map", "ref_map.tif"},
                     {"sec_map", "sec_map.tif"}, {"ref_invmap", "ref_invmap.tif"}, {"sec_invmap", "sec_invmap.tif"}}},
          {"convention",
           "maps: 2-band float32 (x, y) of the unrectified pixel each rectified pixel comes from, NaN outside; "
           "inverse maps the other way; pixel centres at integers; D = x_sec - x_ref; RPCs in the unrectified "
           "images' pixel frames"}};
}

RectifiedPair read_rectified_pair(const fs::path& dir) {
  const char* hint = " (is this a `tessera rectify` output folder? Folders rectified before pair.json existed: "
                     "rerun tessera rectify)";
  if (!fs::is_directory(dir)) fail_input(dir.string(), ": not a folder (expected a `tessera rectify` output folder)");
  const fs::path pair_path = dir / "pair.json", tiles_path = dir / "tiles.json";
  const json pj = read_json_file(pair_path, hint);
  if (!pj.is_object() || pj.value("format", "") != "tessera-rectified-pair")
    fail_input(pair_path.string(), ": not a tessera rectified-pair manifest (\"format\" must be tessera-rectified-pair)");
  RectifiedPair pair;
  pair.dir = dir;
  pair.reference = image_from_json(pj, "reference", pair_path);
  pair.secondary = image_from_json(pj, "secondary", pair_path);
  const json& hr = member(pj, "height_range_m", pair_path);
  const json& size = member(pj, "rectified_size", pair_path);
  if (!hr.is_array() || hr.size() != 2 || !size.is_array() || size.size() != 2)
    fail_input(pair_path.string(), ": height_range_m and rectified_size must be pairs of numbers");
  pair.height_min = hr[0].get<double>();
  pair.height_max = hr[1].get<double>();
  pair.width = size[0].get<i64>();
  pair.height = size[1].get<i64>();
  if (!(pair.height_min < pair.height_max) || pair.width < 1 || pair.height < 1)
    fail_input(pair_path.string(), ": height_range_m must be increasing and rectified_size positive");

  const json tj = read_json_file(tiles_path, hint);
  for (const json& t : member(tj, "tiles", tiles_path)) {
    PairTile tile;
    const json& core = member(t, "core", tiles_path);
    tile.core = Rect{core.at("x").get<i64>(), core.at("y").get<i64>(), core.at("width").get<i64>(),
                     core.at("height").get<i64>()};
    tile.H1 = matrix_from_json(member(t, "H1", tiles_path), tiles_path);
    tile.H2 = matrix_from_json(member(t, "H2", tiles_path), tiles_path);
    pair.tiles.push_back(tile);
  }
  if (pair.tiles.empty()) fail_input(tiles_path.string(), ": no tiles");
  return pair;
}

Eigen::Vector2d RectifiedPair::reference_to_rectified(double x, double y) const {
  const PairTile* best = nullptr;
  double best_d = std::numeric_limits<double>::infinity();
  for (const PairTile& t : tiles) {
    // Distance from (x, y) to the core (0 inside).
    const double dx = std::max({static_cast<double>(t.core.x) - x, 0.0, x - static_cast<double>(t.core.right() - 1)});
    const double dy = std::max({static_cast<double>(t.core.y) - y, 0.0, y - static_cast<double>(t.core.bottom() - 1)});
    const double d = dx * dx + dy * dy;
    if (d < best_d) best_d = d, best = &t;
  }
  const Eigen::Vector3d r = best->H1 * Eigen::Vector3d(x, y, 1.0);
  return r.head<2>() / r.z();
}

}  // namespace tessera::stereo
