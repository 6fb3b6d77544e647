#include "tessera/stereo/pipeline_config.hpp"

#include <cmath>
#include <fstream>
#include <set>
#include <sstream>

#include "tessera/core/error.hpp"
#include "tessera/raster/remap.hpp"
#include "tessera/stereo/align.hpp"
#include "tessera/stereo/chips.hpp"
#include "tessera/stereo/matcher.hpp"
#include "tessera/stereo/pairwise_dsm.hpp"

namespace tessera::stereo {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// One JSON object of the configuration: typed reads by key, every key read
// remembered, and finish() rejecting the keys nobody read.
class ObjectReader {
 public:
  ObjectReader(const json& j, std::string path, const std::string& source, const fs::path& base)
      : j_(j), path_(std::move(path)), source_(source), base_(base) {
    if (!j_.is_object()) fail_input(source_, ": ", where(""), " must be a JSON object");
  }

  std::string where(const std::string& key) const {
    return path_.empty() ? key : key.empty() ? path_ : path_ + "." + key;
  }
  [[noreturn]] void fail(const std::string& key, const std::string& what) const {
    fail_input(source_, ": ", where(key), " ", what);
  }
  bool has(const std::string& key) {
    known_.insert(key);
    return j_.contains(key) && !j_.at(key).is_null();
  }
  const json& at(const std::string& key) const { return j_.at(key); }

  void number(const std::string& key, double& v) {
    if (!has(key)) return;
    if (!at(key).is_number()) fail(key, "must be a number, got " + at(key).dump());
    v = at(key).get<double>();
    if (!std::isfinite(v)) fail(key, "must be finite");
  }
  template <class Int>
  void integer(const std::string& key, Int& v) {
    if (!has(key)) return;
    const json& x = at(key);
    if (!x.is_number_integer()) fail(key, "must be an integer, got " + x.dump());
    v = static_cast<Int>(x.get<std::int64_t>());
  }
  void boolean(const std::string& key, bool& v) {
    if (!has(key)) return;
    if (!at(key).is_boolean()) fail(key, "must be true or false, got " + at(key).dump());
    v = at(key).get<bool>();
  }
  void text(const std::string& key, std::string& v) {
    if (!has(key)) return;
    if (!at(key).is_string()) fail(key, "must be a string, got " + at(key).dump());
    v = at(key).get<std::string>();
  }
  void path(const std::string& key, fs::path& v) {
    std::string s;
    text(key, s);
    if (s.empty()) {
      if (has(key)) fail(key, "must not be empty");
      return;
    }
    v = fs::path(s).is_absolute() ? fs::path(s) : fs::absolute(base_ / s).lexically_normal();
  }
  void strings(const std::string& key, std::vector<std::string>& v) {
    if (!has(key)) return;
    if (!at(key).is_array()) fail(key, "must be a list of strings");
    v.clear();
    for (const json& e : at(key)) {
      if (!e.is_string()) fail(key, "must be a list of strings, holds " + e.dump());
      v.push_back(e.get<std::string>());
    }
  }
  ObjectReader child(const std::string& key) {
    static const json kEmpty = json::object();
    return ObjectReader(has(key) ? at(key) : kEmpty, where(key), source_, base_);
  }
  // The checks that throw InputError of their own (parsers of names,
  // validate()) get the key's path in front of their message.
  template <class F>
  void check(const std::string& key, F&& f) {
    try {
      f();
    } catch (const InputError& e) {
      if (key.empty()) fail_input(source_, ": ", where(""), ": ", e.message());
      fail(key, "= " + describe(key) + ": " + e.message());
    }
  }
  void finish() const {
    for (const auto& [key, value] : j_.items()) {
      if (known_.count(key)) continue;
      std::ostringstream known;
      for (const std::string& k : known_) known << (known.tellp() ? ", " : "") << k;
      fail_input(source_, ": unknown key '", where(key), "' (known: ", known.str(), ")");
    }
  }

 private:
  std::string describe(const std::string& key) const {
    return j_.contains(key) ? j_.at(key).dump() : "(default)";
  }
  const json& j_;
  std::string path_;
  const std::string& source_;
  const fs::path& base_;
  std::set<std::string> known_;
};

void require(bool ok, ObjectReader& r, const std::string& key, const std::string& what) {
  if (!ok) r.fail(key, what);
}

}  // namespace

PipelineConfig parse_pipeline_config(const json& j, const fs::path& base_dir, const std::string& source) {
  PipelineConfig c;
  c.source = source;
  const fs::path base = fs::absolute(base_dir);
  ObjectReader top(j, "", source, base);
  top.text("name", c.name);
  top.path("lidar", c.lidar);
  if (c.lidar.empty()) top.fail("lidar", "is required: the LiDAR DSM (raster or LAS) the ground truth comes from");
  top.path("dem", c.dem);
  if (top.has("height_range_m")) {
    const json& h = top.at("height_range_m");
    if (!h.is_array() || h.size() != 2 || !h[0].is_number() || !h[1].is_number() ||
        !(h[0].get<double>() < h[1].get<double>()))
      top.fail("height_range_m", "must be [MIN, MAX] with MIN < MAX (metres above the ellipsoid), got " + h.dump());
    c.height_range_m = std::array<double, 2>{h[0].get<double>(), h[1].get<double>()};
  }
  if (c.height_range_m && !c.dem.empty()) top.fail("dem", "and height_range_m exclude each other: give one");
  if (!c.height_range_m && c.dem.empty())
    top.fail("height_range_m", "is required (or dem): the heights the scene spans, metres above the ellipsoid");
  // A list of {"id", "image", "imd"} objects under `key`, or every image of the folder under `dir_key`.
  const auto image_list = [&](const std::string& key, const std::string& dir_key, fs::path& dir) {
    std::vector<AoiImage> images;
    top.path(dir_key, dir);
    if (top.has(key)) {
      if (!dir.empty()) top.fail(key, "and " + dir_key + " exclude each other: give one");
      const json& list = top.at(key);
      if (!list.is_array()) top.fail(key, "must be a list of {\"id\", \"image\", \"imd\"} objects");
      for (std::size_t i = 0; i < list.size(); ++i) {
        ObjectReader r(list[i], key + "[" + std::to_string(i) + "]", source, base);
        AoiImage image;
        r.text("id", image.id);
        r.path("image", image.image);
        r.path("imd", image.imd);
        if (image.image.empty()) r.fail("image", "is required: the image file with its RPC");
        if (image.id.empty()) image.id = image.image.stem().string();
        r.finish();
        images.push_back(image);
      }
    } else if (!dir.empty()) {
      images = images_in_folder(dir);
    }
    return images;
  };
  c.images = image_list("images", "images_dir", c.images_dir);
  c.scenes = image_list("scenes", "scenes_dir", c.scenes_dir);
  if (!c.images.empty() && !c.scenes.empty())
    top.fail("scenes", "and images exclude each other: full scenes (cut to the AOI by the chips stage) or chips");
  if (c.images.empty() && c.scenes.empty())
    top.fail("images", "is required (or images_dir, or scenes / scenes_dir): the AOI's images with their RPCs");
  const std::string images_key = c.scenes.empty() ? "images" : "scenes";
  const std::vector<AoiImage>& given = c.scenes.empty() ? c.images : c.scenes;
  if (given.size() < 2) top.fail(images_key, "must name at least two images, got " + std::to_string(given.size()));
  {
    std::set<std::string> ids;
    for (const AoiImage& image : given)
      if (!ids.insert(image.id).second) top.fail(images_key, "holds the id '" + image.id + "' twice");
  }
  if (top.has("aoi_lonlat")) {
    const json& poly = top.at("aoi_lonlat");
    if (!poly.is_array() || poly.size() < 3) top.fail("aoi_lonlat", "must be a list of at least 3 [lon, lat] points");
    for (const json& p : poly) {
      if (!p.is_array() || p.size() != 2 || !p[0].is_number() || !p[1].is_number())
        top.fail("aoi_lonlat", "must be a list of [lon, lat] points, holds " + p.dump());
      c.aoi_lonlat.push_back({p[0].get<double>(), p[1].get<double>()});
    }
  }
  top.path("aoi_kml", c.aoi_kml);
  if (!c.scenes.empty() && c.aoi_lonlat.empty() && c.aoi_kml.empty())
    top.fail("scenes", "need the AOI polygon the chips are cut to: aoi_lonlat or aoi_kml");
  top.path("truth", c.truth);
  top.number("gsd_m", c.gsd_m);
  top.integer("utm_epsg", c.utm_epsg);

  {
    ObjectReader r = top.child("chips");
    r.integer("margin_px", c.chips.margin_px);
    r.text("partial", c.chips.partial);
    require(c.chips.margin_px >= 0, r, "margin_px", "must be >= 0");
    r.check("partial", [&] { parse_partial_cover(c.chips.partial); });
    r.finish();
  }
  {
    ObjectReader r = top.child("toa");
    r.boolean("enabled", c.toa.enabled);
    r.finish();
  }
  {
    ObjectReader r = top.child("keypoints");
    r.integer("window", c.keypoints.window);
    r.integer("margin", c.keypoints.margin);
    r.integer("max_keypoints", c.keypoints.sift.max_keypoints);
    require(c.keypoints.window >= 64, r, "window", "must be >= 64 px");
    require(c.keypoints.margin >= 0, r, "margin", "must be >= 0 px");
    require(c.keypoints.sift.max_keypoints >= 1, r, "max_keypoints", "must be >= 1");
    r.finish();
  }
  {
    ObjectReader r = top.child("adjust");
    r.boolean("enabled", c.adjust.enabled);
    r.text("gauge", c.adjust.gauge);
    r.text("reference", c.adjust.reference);
    r.number("outlier_px", c.adjust.outlier_px);
    r.number("prior_threshold_px", c.adjust.prior_threshold_px);
    r.check("gauge", [&] { geometry::parse_bias_gauge(c.adjust.gauge); });
    require(c.adjust.outlier_px > 0, r, "outlier_px", "must be > 0");
    require(c.adjust.prior_threshold_px > 0, r, "prior_threshold_px", "must be > 0");
    if (!c.adjust.reference.empty()) {
      bool known = false;
      for (const AoiImage& image : given) known = known || image.id == c.adjust.reference;
      require(known, r, "reference", "names no image of the configuration ('" + c.adjust.reference + "')");
    }
    r.finish();
  }
  {
    ObjectReader r = top.child("pairs");
    PairSelectionOptions& s = c.pairs.selection;
    r.number("off_nadir_max_deg", s.off_nadir_max_deg);
    r.number("intersection_min_deg", s.intersection_min_deg);
    r.number("intersection_max_deg", s.intersection_max_deg);
    r.number("max_time_difference_days", s.max_time_difference_days);
    r.integer("max_pairs_per_image", s.max_pairs_per_image);
    r.integer("max_pairs", c.pairs.max_pairs);
    require(c.pairs.max_pairs >= 0, r, "max_pairs", "must be >= 0 (0: every selected pair)");
    r.check("", [&] { s.validate(); });
    r.finish();
  }
  {
    ObjectReader r = top.child("rectify");
    r.integer("tile", c.rectify.tile);
    r.integer("overlap", c.rectify.overlap);
    r.text("interpolation", c.rectify.interpolation);
    r.integer("min_matches", c.rectify.min_matches);
    r.number("dem_margin_m", c.rectify.dem_margin_m);
    require(c.rectify.tile >= 64, r, "tile", "must be >= 64 pixels");
    require(c.rectify.overlap >= 0, r, "overlap", "must be >= 0");
    require(c.rectify.min_matches >= 0, r, "min_matches", "must be >= 0");
    require(c.rectify.dem_margin_m >= 0, r, "dem_margin_m", "must be >= 0");
    r.check("interpolation", [&] { raster::parse_interpolation(c.rectify.interpolation); });
    r.finish();
  }
  {
    ObjectReader r = top.child("match");
    r.text("algo", c.match.algo);
    r.integer("paths", c.match.paths);
    r.text("cost", c.match.cost);
    r.number("lr_check", c.match.lr_check);
    r.text("range_source", c.match.range_source);
    r.integer("range_margin", c.match.range_margin);
    r.integer("tile", c.match.tile);
    r.check("algo", [&] { parse_matcher_algo(c.match.algo); });
    r.check("cost", [&] { parse_sgm_cost(c.match.cost); });
    r.check("range_source", [&] { parse_range_source(c.match.range_source); });
    require(c.match.paths == 4 || c.match.paths == 8, r, "paths", "must be 4 or 8");
    require(c.match.algo != "mgm" || c.match.paths == 8, r, "paths", "must be 8 with algo = mgm");
    require(c.match.tile >= 64, r, "tile", "must be >= 64 pixels");
    require(c.match.range_margin >= 0 && c.match.range_margin <= 500, r, "range_margin", "must lie in 0..500");
    r.finish();
  }
  {
    ObjectReader r = top.child("dsm");
    r.number("gsd_m", c.dsm.gsd_m);
    r.text("statistic", c.dsm.statistic);
    r.number("max_residual_px", c.dsm.max_residual_px);
    r.number("height_margin_m", c.dsm.height_margin_m);
    require(c.dsm.gsd_m >= 0, r, "gsd_m", "must be >= 0 (0: the reference's ground sample)");
    require(c.dsm.height_margin_m >= 0, r, "height_margin_m", "must be >= 0");
    r.check("statistic", [&] { parse_cell_statistic(c.dsm.statistic); });
    r.finish();
  }
  {
    ObjectReader r = top.child("fuse");
    r.integer("min_count", c.fuse.min_count);
    require(c.fuse.min_count >= 1, r, "min_count", "must be >= 1");
    r.finish();
  }
  {
    ObjectReader r = top.child("align");
    r.number("max_shift_m", c.align.max_shift_m);
    r.number("clip_m", c.align.clip_m);
    r.text("cells", c.align.cells);
    r.number("min_height_m", c.align.min_height_m);
    r.number("max_building_m", c.align.max_building_m);
    r.check("cells", [&] { parse_align_cells(c.align.cells); });
    require(c.align.max_shift_m > 0, r, "max_shift_m", "must be > 0");
    require(c.align.clip_m > 0, r, "clip_m", "must be > 0");
    require(c.align.min_height_m > 0, r, "min_height_m", "must be > 0");
    require(c.align.max_building_m > 0, r, "max_building_m", "must be > 0");
    r.finish();
  }
  {
    ObjectReader r = top.child("ground_truth");
    r.number("lrrl_threshold_px", c.ground_truth.lrrl_threshold_px);
    r.integer("max_gap_cells", c.ground_truth.max_gap_cells);
    require(c.ground_truth.lrrl_threshold_px > 0, r, "lrrl_threshold_px", "must be > 0");
    require(c.ground_truth.max_gap_cells >= 1, r, "max_gap_cells", "must be >= 1");
    r.finish();
  }
  {
    ObjectReader r = top.child("masks");
    r.number("min_height_m", c.masks.min_height_m);
    r.number("max_building_m", c.masks.max_building_m);
    require(c.masks.min_height_m > 0, r, "min_height_m", "must be > 0");
    require(c.masks.max_building_m > 0, r, "max_building_m", "must be > 0");
    r.finish();
  }
  {
    ObjectReader r = top.child("export");
    r.boolean("kitti", c.export_.kitti);
    r.finish();
  }
  {
    ObjectReader r = top.child("eval");
    r.strings("matchers", c.eval.matchers);
    for (const std::string& m : c.eval.matchers) r.check("matchers", [&] { parse_matcher_algo(m); });
    r.finish();
  }
  top.finish();
  return c;
}

PipelineConfig read_pipeline_config(const fs::path& path) {
  std::ifstream in(path);
  if (!in) fail_input(path.string(), ": cannot read the configuration");
  json j;
  try {
    j = json::parse(in);
  } catch (const json::exception& e) {
    fail_input(path.string(), ": not JSON (", printable(e.what(), 200), ")");
  }
  PipelineConfig c = parse_pipeline_config(j, fs::absolute(path).parent_path(), path.string());
  c.source = fs::absolute(path);
  return c;
}

json PipelineConfig::stage_options(const std::string& stage) const {
  const json all = to_json();
  if (!all.contains(stage)) fail_input("no stage '", stage, "' in the configuration");
  return all.at(stage);
}

json PipelineConfig::to_json() const {
  const auto opt_path = [](const fs::path& p) { return p.empty() ? json(nullptr) : json(p.string()); };
  json j;
  j["name"] = name;
  const auto list = [&](const std::vector<AoiImage>& images) {
    json l = json::array();
    for (const AoiImage& image : images)
      l.push_back({{"id", image.id}, {"image", image.image.string()}, {"imd", opt_path(image.imd)}});
    return l;
  };
  if (!scenes.empty()) j["scenes"] = list(scenes);
  else j["images"] = list(images);
  j["lidar"] = lidar.string();
  if (height_range_m) j["height_range_m"] = {(*height_range_m)[0], (*height_range_m)[1]};
  if (!dem.empty()) j["dem"] = dem.string();
  if (!aoi_lonlat.empty()) j["aoi_lonlat"] = aoi_lonlat;
  j["aoi_kml"] = opt_path(aoi_kml);
  j["truth"] = opt_path(truth);
  j["gsd_m"] = gsd_m;
  j["utm_epsg"] = utm_epsg;
  const PairSelectionOptions& s = pairs.selection;
  j["chips"] = {{"margin_px", chips.margin_px}, {"partial", chips.partial}};
  j["toa"] = {{"enabled", toa.enabled}};
  j["keypoints"] = {{"window", keypoints.window},
                    {"margin", keypoints.margin},
                    {"max_keypoints", keypoints.sift.max_keypoints}};
  j["adjust"] = {{"enabled", adjust.enabled},
                 {"gauge", adjust.gauge},
                 {"reference", adjust.reference},
                 {"outlier_px", adjust.outlier_px},
                 {"prior_threshold_px", adjust.prior_threshold_px}};
  j["pairs"] = {{"off_nadir_max_deg", s.off_nadir_max_deg},
                {"intersection_min_deg", s.intersection_min_deg},
                {"intersection_max_deg", s.intersection_max_deg},
                {"max_time_difference_days",
                 std::isfinite(s.max_time_difference_days) ? json(s.max_time_difference_days) : json(nullptr)},
                {"max_pairs_per_image", s.max_pairs_per_image},
                {"max_pairs", pairs.max_pairs}};
  j["rectify"] = {{"tile", rectify.tile},
                  {"overlap", rectify.overlap},
                  {"interpolation", rectify.interpolation},
                  {"min_matches", rectify.min_matches},
                  {"dem_margin_m", rectify.dem_margin_m}};
  j["match"] = {{"algo", match.algo},           {"paths", match.paths},
                {"cost", match.cost},           {"lr_check", match.lr_check},
                {"range_source", match.range_source}, {"range_margin", match.range_margin},
                {"tile", match.tile}};
  j["dsm"] = {{"gsd_m", dsm.gsd_m},
              {"statistic", dsm.statistic},
              {"max_residual_px", dsm.max_residual_px},
              {"height_margin_m", dsm.height_margin_m}};
  j["fuse"] = {{"min_count", fuse.min_count}};
  j["align"] = {{"max_shift_m", align.max_shift_m},
                {"clip_m", align.clip_m},
                {"cells", align.cells},
                {"min_height_m", align.min_height_m},
                {"max_building_m", align.max_building_m}};
  j["ground_truth"] = {{"lrrl_threshold_px", ground_truth.lrrl_threshold_px},
                       {"max_gap_cells", ground_truth.max_gap_cells}};
  j["masks"] = {{"min_height_m", masks.min_height_m}, {"max_building_m", masks.max_building_m}};
  j["export"] = {{"kitti", export_.kitti}};
  j["eval"] = {{"matchers", eval.matchers}};
  return j;
}

}  // namespace tessera::stereo
