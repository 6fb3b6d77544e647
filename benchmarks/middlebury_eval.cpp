// middlebury_eval: matchers side by side on Middlebury pairs, scored as the
// field scores them (stereo/eval: disparity_scores.hpp, middlebury.hpp).
//
//   middlebury_eval [--matcher SPEC]... [--json FILE] PAIR_DIR...
//
// A PAIR_DIR is a Middlebury pair in either layout middlebury.hpp reads
// (2003: left.png, right.png, disp_left.tif, occlusion.png; 2006: view1.png,
// view5.png, disp1.png). A SPEC names a matcher and optionally overrides its
// options: NAME or NAME:KEY=VALUE,KEY=VALUE (e.g. "sgm:p1=10,p2=120"). The
// names:
//   sgm        sgm_match() with SgmOptions' defaults (sgm.hpp);
//   mgm        sgm_match() with mgm_default_options() (MGM's aggregation);
//   opencv-hh  OpenCV's StereoSGBM through opencv_sgbm_match() with
//              OpenCvSgbmOptions' defaults in MODE_HH (matcher_opencv.hpp:
//              block 5, P1 = 8 * 25, P2 = 32 * 25, preFilterCap 63,
//              uniqueness 10 %, disp12MaxDiff 1, speckle window 100, range 1);
//   opencv-sgbm, opencv-3way  the same in MODE_SGBM / MODE_SGBM_3WAY.
// Without --matcher: sgm, mgm and opencv-hh. Every matcher searches the pair's
// range (D in [-R, 0], middlebury.hpp). The same name may appear several
// times with different overrides (each is one column).
//
// Per pair and matcher: bad-1 and bad-2 (% of evaluated pixels; holes count
// as errors), density (% of evaluated pixels with a disparity), MAE (px,
// over the pixels with a disparity), and "sub-px": the median |D - D_truth|
// over the pixels where EVERY listed matcher is within 1 px (the same
// pixels for all, so a sparser matcher cannot look finer by dropping hard
// pixels), with their count; and the matcher's seconds (one run, one
// thread for OpenCV; our SGM single-threaded too). Evaluated pixels: known
// truth, not occluded (2003 mask), true match inside the right image.
// --json FILE writes the same figures as JSON.
//
// benchmarks/bench_middlebury.sh runs it over every pair of the shared data.
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "tessera/core/error.hpp"
#include "tessera/core/raster_source.hpp"
#include "tessera/core/timer.hpp"
#include "tessera/stereo/disparity_scores.hpp"
#include "tessera/stereo/matcher_opencv.hpp"
#include "tessera/stereo/middlebury.hpp"
#include "tessera/stereo/sgm.hpp"

namespace {

using namespace tessera;
using namespace tessera::stereo;
using nlohmann::json;

using Overrides = std::vector<std::pair<std::string, std::string>>;

double to_double(const std::string& key, const std::string& v) {
  try {
    std::size_t used = 0;
    const double d = std::stod(v, &used);
    if (used == v.size()) return d;
  } catch (const std::exception&) {
  }
  fail_input("matcher option ", key, " = '", v, "': not a number");
}
int to_int(const std::string& key, const std::string& v) {
  const double d = to_double(key, v);
  if (d != static_cast<int>(d)) fail_input("matcher option ", key, " = '", v, "': not an integer");
  return static_cast<int>(d);
}
bool to_bool(const std::string& key, const std::string& v) {
  if (v == "1" || v == "true") return true;
  if (v == "0" || v == "false") return false;
  fail_input("matcher option ", key, " = '", v, "': must be 0/1 or true/false");
}

// SgmOptions by field name.
void apply(SgmOptions& o, const std::string& k, const std::string& v) {
  if (k == "cost") o.cost = parse_sgm_cost(v);
  else if (k == "aggregation") o.aggregation = parse_sgm_aggregation(v);
  else if (k == "census_width") o.census_width = to_int(k, v);
  else if (k == "census_height") o.census_height = to_int(k, v);
  else if (k == "paths") o.paths = to_int(k, v);
  else if (k == "p1") o.p1 = to_int(k, v);
  else if (k == "p2") o.p2 = to_int(k, v);
  else if (k == "p2_gradient_scale") o.p2_gradient_scale = to_double(k, v);
  else if (k == "subpixel") o.subpixel = to_bool(k, v);
  else if (k == "subpixel_fit") o.subpixel_fit = v == "equiangular" ? SubpixelFit::Equiangular : v == "parabola" ? SubpixelFit::Parabola : (fail_input("sgm option subpixel_fit = '", v, "': parabola or equiangular"), SubpixelFit::Parabola);
  else if (k == "uniqueness_ratio") o.uniqueness_ratio = to_double(k, v);
  else if (k == "lr_max_diff") o.lr_max_diff = to_double(k, v);
  else if (k == "speckle_max_size") o.speckle_max_size = to_int(k, v);
  else if (k == "speckle_max_diff") o.speckle_max_diff = to_double(k, v);
  else if (k == "simd") o.simd = parse_simd_path(v);
  else fail_input("unknown sgm option '", k, "'");
}

void apply(OpenCvSgbmOptions& o, const std::string& k, const std::string& v) {
  if (k == "mode") o.mode = parse_opencv_sgbm_mode(v);
  else if (k == "block_size") o.block_size = to_int(k, v);
  else if (k == "p1") o.p1 = to_int(k, v);
  else if (k == "p2") o.p2 = to_int(k, v);
  else if (k == "pre_filter_cap") o.pre_filter_cap = to_int(k, v);
  else if (k == "uniqueness_ratio") o.uniqueness_ratio = to_int(k, v);
  else if (k == "lr_max_diff") o.lr_max_diff = to_int(k, v);
  else if (k == "speckle_window") o.speckle_window = to_int(k, v);
  else if (k == "speckle_range") o.speckle_range = to_int(k, v);
  else fail_input("unknown opencv option '", k, "'");
}

struct Matcher {
  std::string label;  // the SPEC as given
  std::function<Image<float>(const MiddleburyPair&)> run;
};

// The matchers by name; each takes the pair's range and the overrides.
Matcher make_matcher(const std::string& spec) {
  const auto colon = spec.find(':');
  const std::string name = spec.substr(0, colon);
  Overrides overrides;
  if (colon != std::string::npos) {
    std::stringstream ss(spec.substr(colon + 1));
    std::string item;
    while (std::getline(ss, item, ',')) {
      const auto eq = item.find('=');
      if (eq == std::string::npos) fail_input("matcher ", spec, ": '", item, "' is not KEY=VALUE");
      overrides.emplace_back(item.substr(0, eq), item.substr(eq + 1));
    }
  }
  const auto view_of = [](const Image<std::uint8_t>& img) { return img.cview(); };
  if (name == "sgm" || name == "mgm") {
    SgmOptions base = name == "mgm" ? mgm_default_options() : SgmOptions{};
    for (const auto& [k, v] : overrides) apply(base, k, v);
    return {spec, [base, view_of](const MiddleburyPair& p) {
              SgmOptions o = base;
              o.dmin = p.dmin;
              o.dmax = p.dmax;
              Image<float> disp(p.left.width(), p.left.height());
              sgm_match<std::uint8_t>(view_of(p.left), view_of(p.right), disp.view(), o);
              return disp;
            }};
  }
  const std::map<std::string, OpenCvSgbmMode> modes = {
      {"opencv-hh", OpenCvSgbmMode::HH}, {"opencv-sgbm", OpenCvSgbmMode::SGBM}, {"opencv-3way", OpenCvSgbmMode::ThreeWay}};
  if (const auto m = modes.find(name); m != modes.end()) {
    OpenCvSgbmOptions base;
    base.mode = m->second;
    for (const auto& [k, v] : overrides) apply(base, k, v);
    return {spec, [base, view_of](const MiddleburyPair& p) {
              OpenCvSgbmOptions o = base;
              o.dmin = p.dmin;
              o.dmax = p.dmax;
              Image<float> disp(p.left.width(), p.left.height());
              opencv_sgbm_match<std::uint8_t>(view_of(p.left), view_of(p.right), disp.view(), o);
              return disp;
            }};
  }
  fail_input("unknown matcher '", name, "': allowed are sgm, mgm, opencv-hh, opencv-sgbm, opencv-3way");
}

int run(int argc, char** argv) {
  std::vector<std::string> specs, dirs;
  std::string json_path;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if ((a == "--matcher" || a == "--json") && i + 1 >= argc) fail_input(a, " needs a value");
    if (a == "--matcher") specs.push_back(argv[++i]);
    else if (a == "--json") json_path = argv[++i];
    else if (a == "-h" || a == "--help") {
      std::printf("usage: middlebury_eval [--matcher SPEC]... [--json FILE] PAIR_DIR...\n");
      return 0;
    } else dirs.push_back(a);
  }
  if (dirs.empty()) fail_input("middlebury_eval: name at least one pair folder");
  if (specs.empty()) specs = {"sgm", "mgm", "opencv-hh"};
  std::vector<Matcher> matchers;
  for (const auto& s : specs) matchers.push_back(make_matcher(s));

  json out = json::array();
  for (const auto& dir : dirs) {
    const MiddleburyPair pair = read_middlebury_pair(dir);
    std::vector<Image<float>> truth_band;
    truth_band.push_back(Image<float>(pair.truth.width(), pair.truth.height()));
    copy_pixels(pair.truth.cview(), truth_band.back().view());
    const ImageRaster<float> truth(std::move(truth_band));
    std::vector<Image<float>> maps;
    std::vector<double> seconds;
    for (const auto& m : matchers) {
      const Stopwatch t;
      maps.push_back(m.run(pair));
      seconds.push_back(t.seconds());
    }
    std::vector<View<const float>> views;
    for (const auto& m : maps) views.push_back(m.cview());
    const CommonSubpixelErrors common = common_subpixel_errors(views, truth.band(0).cview());
    std::printf("%s (%s, %lld x %lld, D in [%d, %d], %lld evaluated pixels, %lld where all are within 1 px)\n",
                pair.name.c_str(), pair.layout.c_str(), static_cast<long long>(pair.left.width()),
                static_cast<long long>(pair.left.height()), pair.dmin, pair.dmax,
                static_cast<long long>(pair.evaluated()), static_cast<long long>(common.pixels));
    std::printf("  %-40s %7s %7s %8s %7s %7s %7s\n", "matcher", "bad-1%", "bad-2%", "density%", "MAE", "sub-px",
                "seconds");
    json jp = {{"pair", pair.name}, {"layout", pair.layout}, {"dmin", pair.dmin}, {"dmax", pair.dmax},
               {"common_pixels", common.pixels}, {"matchers", json::array()}};
    for (std::size_t k = 0; k < maps.size(); ++k) {
      std::vector<Image<float>> band;
      band.push_back(std::move(maps[k]));
      const ImageRaster<float> disp(std::move(band));
      StreamOptions so;
      so.threads = 1;
      const DisparityScores s = evaluate_disparity(disp, truth, nullptr, {.stream = so}).all;
      std::printf("  %-40s %7.2f %7.2f %8.2f %7.3f %7.3f %7.3f\n", matchers[k].label.c_str(), 100 * s.bad(1),
                  100 * s.bad(2), 100 * s.density(), s.mae(), common.median_abs[k], seconds[k]);
      json jm = s.to_json();
      jm["matcher"] = matchers[k].label;
      jm["median_subpixel_abs"] = common.median_abs[k];
      jm["seconds"] = seconds[k];
      jp["matchers"].push_back(jm);
    }
    out.push_back(jp);
  }
  if (!json_path.empty()) std::ofstream(json_path) << out.dump(2) << "\n";
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return run(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "middlebury_eval: %s\n", e.what());
    return 2;
  }
}
