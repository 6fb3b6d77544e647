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
// --json FILE writes the same figures as JSON; --error-maps DIR writes a PNG
// per pair and matcher (PAIR_K.png, K the matcher's column: grey not
// evaluated, black hole, green within 1 px, yellow within 2, red beyond). With MIDDLEBURY_EVAL_VERBOSE
// set, our SGM's summary (its rejections by test) goes to stderr.
//
// benchmarks/bench_middlebury.sh runs it over every pair of the shared data.
#include <algorithm>
#include <array>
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
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <cmath>

#include "tessera/core/error.hpp"
#include "tessera/core/raster_source.hpp"
#include "tessera/core/timer.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "tessera/stereo/disparity_scores.hpp"
#include "tessera/stereo/exact_truth.hpp"
#include "tessera/stereo/matcher_opencv.hpp"
#include "tessera/stereo/middlebury.hpp"
#include "tessera/stereo/rectified_pair.hpp"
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
  else if (k == "median_filter") o.median_filter = to_bool(k, v);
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

// What the matchers run on and are scored against: a Middlebury pair
// (intensities 0..255 as floats) or a synthetic AOI's rectified pair.
struct EvalPair {
  std::string name, layout;
  Image<float> left, right;
  Image<float> truth;        // D = q_x - p_x, NaN where not evaluated
  Image<std::uint8_t> roof;  // synthetic only: 1 on roofs
  int dmin = 0, dmax = 0;
};

Image<float> to_float(const Image<std::uint8_t>& img) {
  Image<float> f(img.rect());
  for (i64 y = 0; y < img.height(); ++y)
    for (i64 x = 0; x < img.width(); ++x) f.view()(x, y) = img.cview()(x, y);
  return f;
}

EvalPair middlebury(const std::string& dir) {
  MiddleburyPair m = read_middlebury_pair(dir);
  EvalPair p;
  p.name = m.name;
  p.layout = m.layout;
  p.left = to_float(m.left);
  p.right = to_float(m.right);
  p.truth = std::move(m.truth);
  p.dmin = m.dmin;
  p.dmax = m.dmax;
  return p;
}

// A rectified pair of a synthetic AOI (tessera synth / demo) scored against
// its exact correspondences (exact_truth.hpp): the truth folder is
// TRUTH_DIR, by default the "truth" folder beside the reference image's
// folder (aoi/images/ID.tif -> aoi/truth); image ids are the images' stems.
// The range: D_exact's min and max, 8 px wider on both sides.
EvalPair synthetic(const std::filesystem::path& rect_dir, std::filesystem::path truth_dir) {
  const RectifiedPair rp = read_rectified_pair(rect_dir);
  if (truth_dir.empty()) truth_dir = rp.reference.image.parent_path().parent_path() / "truth";
  const std::string ref_id = rp.reference.image.stem().string(), sec_id = rp.secondary.image.stem().string();
  const SyntheticTruth st = read_synthetic_truth(truth_dir / "truth.json");
  EvalPair p;
  p.name = "synthetic " + ref_id + "/" + sec_id;
  p.layout = "exact";
  p.left = raster::read_image<float>(rp.ref_rect());
  p.right = raster::read_image<float>(rp.sec_rect());
  p.truth = Image<float>(rp.width, rp.height);
  p.roof = Image<std::uint8_t>(rp.width, rp.height);
  ExactTruthOptions eo;
  eo.labels = truth_dir / "labels.tif";
  eo.exact_disparity = p.truth.view();
  eo.on_roof = p.roof.view();
  // Any disparity file of the frame will do: only the exact side is used.
  compare_with_exact_truth(rp, rp.ref_rect(), truth_dir / ("points_" + ref_id + ".tif"),
                           truth_dir / ("points_" + sec_id + ".tif"), st.true_rpc(sec_id), st.utm_epsg, eo);
  double lo = 1e30, hi = -1e30;
  for (i64 y = 0; y < p.truth.height(); ++y)
    for (i64 x = 0; x < p.truth.width(); ++x)
      if (const float t = p.truth.cview()(x, y); std::isfinite(t)) lo = std::min(lo, double(t)), hi = std::max(hi, double(t));
  if (lo > hi) fail_input("synthetic pair ", rect_dir.string(), ": no pixel has an exact correspondence");
  p.dmin = static_cast<int>(std::floor(lo)) - 8;
  p.dmax = static_cast<int>(std::ceil(hi)) + 8;
  return p;
}

struct Matcher {
  std::string label;  // the SPEC as given
  std::function<Image<float>(const EvalPair&)> run;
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
  const auto view_of = [](const Image<float>& img) { return img.cview(); };
  if (name == "sgm" || name == "mgm") {
    SgmOptions base = name == "mgm" ? mgm_default_options() : SgmOptions{};
    for (const auto& [k, v] : overrides) apply(base, k, v);
    return {spec, [base, view_of](const EvalPair& p) {
              SgmOptions o = base;
              o.dmin = p.dmin;
              o.dmax = p.dmax;
              Image<float> disp(p.left.width(), p.left.height());
              const SgmSummary s = sgm_match<float>(view_of(p.left), view_of(p.right), disp.view(), o);
              if (std::getenv("MIDDLEBURY_EVAL_VERBOSE")) std::fprintf(stderr, "%s\n", s.brief().c_str());
              return disp;
            }};
  }
  const std::map<std::string, OpenCvSgbmMode> modes = {
      {"opencv-hh", OpenCvSgbmMode::HH}, {"opencv-sgbm", OpenCvSgbmMode::SGBM}, {"opencv-3way", OpenCvSgbmMode::ThreeWay}};
  if (const auto m = modes.find(name); m != modes.end()) {
    OpenCvSgbmOptions base;
    base.mode = m->second;
    for (const auto& [k, v] : overrides) apply(base, k, v);
    return {spec, [base, view_of](const EvalPair& p) {
              OpenCvSgbmOptions o = base;
              o.dmin = p.dmin;
              o.dmax = p.dmax;
              Image<float> disp(p.left.width(), p.left.height());
              opencv_sgbm_match<float>(view_of(p.left), view_of(p.right), disp.view(), o);
              return disp;
            }};
  }
  fail_input("unknown matcher '", name, "': allowed are sgm, mgm, opencv-hh, opencv-sgbm, opencv-3way");
}

// An error map: grey where not evaluated, black a hole, green within 1 px,
// yellow within 2 px, red beyond.
void write_error_map(View<const float> disp, View<const float> truth, const std::filesystem::path& file) {
  cv::Mat img(static_cast<int>(truth.height()), static_cast<int>(truth.width()), CV_8UC3);
  for (i64 y = 0; y < truth.height(); ++y)
    for (i64 x = 0; x < truth.width(); ++x) {
      const double t = truth(x, y), d = disp(x, y), e = std::abs(d - t);
      cv::Vec3b c = !std::isfinite(t) ? cv::Vec3b(128, 128, 128)
                    : std::isnan(d)   ? cv::Vec3b(0, 0, 0)
                    : e <= 1          ? cv::Vec3b(0, 160, 0)
                    : e <= 2          ? cv::Vec3b(0, 220, 220)
                                      : cv::Vec3b(0, 0, 255);
      img.at<cv::Vec3b>(int(y), int(x)) = c;
    }
  std::filesystem::create_directories(file.parent_path());
  cv::imwrite(file.string(), img);
}

i64 finite_pixels(const Image<float>& img) {
  i64 n = 0;
  for (i64 y = 0; y < img.height(); ++y)
    for (i64 x = 0; x < img.width(); ++x) n += std::isfinite(img.cview()(x, y));
  return n;
}

// On the pixels where every map is within 1 px: per map, the histogram of
// the signed error D - D_truth (20 bins of 0.1 px over [-1, 1]) and of the
// fractional part of D (10 bins of 0.1), in percent.
void print_histograms(const std::vector<Image<float>>& maps, const std::vector<Matcher>& matchers,
                      const Image<float>& truth) {
  std::vector<std::array<double, 20>> err(maps.size());
  std::vector<std::array<double, 10>> frac(maps.size() + 1);  // the last: the truth's
  for (auto& e : err) e.fill(0);
  for (auto& f : frac) f.fill(0);
  double n = 0;
  for (i64 y = 0; y < truth.height(); ++y)
    for (i64 x = 0; x < truth.width(); ++x) {
      const double t = truth.cview()(x, y);
      if (!std::isfinite(t)) continue;
      bool all = true;
      for (const auto& m : maps) all = all && std::abs(double(m.cview()(x, y)) - t) <= 1.0;
      if (!all) continue;
      ++n;
      frac.back()[std::clamp(static_cast<int>(std::floor((t - std::floor(t)) * 10)), 0, 9)] += 1;
      for (std::size_t k = 0; k < maps.size(); ++k) {
        const double d = maps[k].cview()(x, y);
        err[k][std::clamp(static_cast<int>(std::floor((d - t + 1.0) * 10)), 0, 19)] += 1;
        frac[k][std::clamp(static_cast<int>(std::floor((d - std::floor(d)) * 10)), 0, 9)] += 1;
      }
    }
  if (n == 0) return;
  std::printf("  signed error D - D_truth on the common pixels, %% per 0.1 px bin from -1 to 1:\n");
  for (std::size_t k = 0; k < maps.size(); ++k) {
    std::printf("    %-28s", matchers[k].label.substr(0, 28).c_str());
    for (double v : err[k]) std::printf(" %4.1f", 100 * v / n);
    std::printf("\n");
  }
  std::printf("  fractional part of D on the common pixels, %% per 0.1 bin from 0 to 1 (pixel-locking: peaks at 0):\n");
  for (std::size_t k = 0; k <= maps.size(); ++k) {
    std::printf("    %-28s", k < maps.size() ? matchers[k].label.substr(0, 28).c_str() : "(truth)");
    for (double v : frac[k]) std::printf(" %4.1f", 100 * v / n);
    std::printf("\n");
  }
}

int run(int argc, char** argv) {
  std::vector<std::string> specs, dirs, synthetic_dirs;
  std::string json_path, maps_dir, truth_dir;
  bool histograms = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if ((a == "--matcher" || a == "--json" || a == "--error-maps" || a == "--synthetic" || a == "--truth") &&
        i + 1 >= argc)
      fail_input(a, " needs a value");
    if (a == "--matcher") specs.push_back(argv[++i]);
    else if (a == "--error-maps") maps_dir = argv[++i];
    else if (a == "--json") json_path = argv[++i];
    else if (a == "--synthetic") synthetic_dirs.push_back(argv[++i]);
    else if (a == "--truth") truth_dir = argv[++i];
    else if (a == "--histograms") histograms = true;
    else if (a == "-h" || a == "--help") {
      std::printf("usage: middlebury_eval [--matcher SPEC]... [--json FILE] [--error-maps DIR] [--histograms]\n"
                  "                       [--synthetic RECT_DIR [--truth TRUTH_DIR]]... [PAIR_DIR...]\n");
      return 0;
    } else dirs.push_back(a);
  }
  if (dirs.empty() && synthetic_dirs.empty()) fail_input("middlebury_eval: name at least one pair folder");
  if (specs.empty()) specs = {"sgm", "mgm", "opencv-hh"};
  std::vector<Matcher> matchers;
  for (const auto& s : specs) matchers.push_back(make_matcher(s));

  json out = json::array();
  std::vector<std::function<EvalPair()>> pairs;
  for (const auto& d : dirs) pairs.push_back([d] { return middlebury(d); });
  for (const auto& d : synthetic_dirs) pairs.push_back([d, truth_dir] { return synthetic(d, truth_dir); });
  for (const auto& load : pairs) {
    const EvalPair pair = load();
    std::vector<Image<float>> truth_band;
    truth_band.push_back(Image<float>(pair.truth.rect()));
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
    // Off roofs (the synthetic AOI's ground: terrain and roads).
    CommonSubpixelErrors ground;
    if (!pair.roof.cview().empty()) {
      Image<float> ground_truth(pair.truth.rect());
      for (i64 y = 0; y < ground_truth.height(); ++y)
        for (i64 x = 0; x < ground_truth.width(); ++x)
          ground_truth.view()(x, y) = pair.roof.cview()(x, y) ? NAN : pair.truth.cview()(x, y);
      ground = common_subpixel_errors(views, ground_truth.cview());
    }
    std::printf("%s (%s, %lld x %lld, D in [%d, %d], %lld evaluated pixels, %lld where all are within 1 px)\n",
                pair.name.c_str(), pair.layout.c_str(), static_cast<long long>(pair.left.width()),
                static_cast<long long>(pair.left.height()), pair.dmin, pair.dmax,
                static_cast<long long>(finite_pixels(pair.truth)), static_cast<long long>(common.pixels));
    std::printf("  %-40s %7s %7s %8s %7s %7s %7s%s\n", "matcher", "bad-1%", "bad-2%", "density%", "MAE", "sub-px",
                "seconds", pair.roof.cview().empty() ? "" : " sub-px-ground");
    json jp = {{"pair", pair.name}, {"layout", pair.layout}, {"dmin", pair.dmin}, {"dmax", pair.dmax},
               {"common_pixels", common.pixels}, {"matchers", json::array()}};
    for (std::size_t k = 0; k < maps.size(); ++k) {
      if (!maps_dir.empty()) {
        std::string file = pair.name + "_" + std::to_string(k) + ".png";
        std::replace(file.begin(), file.end(), '/', '_');
        std::replace(file.begin(), file.end(), ' ', '_');
        write_error_map(maps[k].cview(), truth.band(0).cview(), std::filesystem::path(maps_dir) / file);
      }
      std::vector<Image<float>> band;
      band.push_back(Image<float>(maps[k].rect()));
      copy_pixels(maps[k].cview(), band.back().view());
      const ImageRaster<float> disp(std::move(band));
      StreamOptions so;
      so.threads = 1;
      const DisparityScores s = evaluate_disparity(disp, truth, nullptr, {.stream = so}).all;
      std::printf("  %-40s %7.2f %7.2f %8.2f %7.3f %7.3f %7.3f", matchers[k].label.c_str(), 100 * s.bad(1),
                  100 * s.bad(2), 100 * s.density(), s.mae(), common.median_abs[k], seconds[k]);
      if (!pair.roof.cview().empty()) std::printf(" %7.3f", ground.median_abs[k]);
      std::printf("\n");
      json jm = s.to_json();
      jm["matcher"] = matchers[k].label;
      jm["median_subpixel_abs"] = common.median_abs[k];
      if (!pair.roof.cview().empty()) jm["median_subpixel_abs_ground"] = ground.median_abs[k];
      jm["seconds"] = seconds[k];
      jp["matchers"].push_back(jm);
    }
    if (histograms) print_histograms(maps, matchers, pair.truth);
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
