// tessera match LEFT RIGHT OUT.tif: stereo matching of a rectified pair
// (thin front end over tessera::stereo::match_rasters).
//
//   tessera match LEFT RIGHT OUT.tif --dmin A --dmax B [--algo sgm|mgm|opencv-sgbm]
//       [--paths 8] [--cost census|ad-grad] [--lr-check 1] [--tile 500]
//       [--memory 512M] [--threads N] [--right OUT_R.tif] [--quicklook OUT.png]
//   tessera match LEFT RIGHT OUT.tif --ranges RECT/tiles.json
//       [--range-source coarse|matches|rpc] [--range-cell 50] [--range-margin 2] ...
//   tessera match LEFT RIGHT OUT.tif --dmin A --dmax B --range-source coarse ...
//
// With --ranges, each tile matches over its own range taken from the
// rectification plan that `tessera rectify` wrote next to the rectified
// chips (tiles.json; LEFT must be its ref_rect.tif frame): measured by a
// coarse matching pass over the plan's RPC envelope (coarse, the default;
// stereo/coarse_ranges.hpp), or the SIFT matches' ranges, or the RPC
// bounds, painted onto a grid over the rectified frame. --dmin/--dmax are
// then optional: the range of tiles the grid says nothing about (with the
// nearest-cell fill, none). Without --ranges, --range-source coarse runs the
// coarse pass over [--dmin, --dmax] (which short cells then keep).
//
// Inputs: anything GDAL reads, or chip files (band 1 is matched). The
// disparity D = q_x - p_x (left = reference) is written as float32, NaN =
// invalid, streamed tile by tile into a temporary chip next to OUT, then
// exported as a tiled GeoTIFF; every output is published atomically (the
// temporary chip is removed whatever happens).

#include <filesystem>
#include <iostream>
#include <memory>

#include "commands.hpp"
#include "tessera/core/error.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "tessera/stereo/coarse_ranges.hpp"
#include "tessera/stereo/matcher.hpp"

namespace tessera::app {

namespace fs = std::filesystem;

namespace {

struct MatchFlags {
  std::string left, right, out;
  std::string right_out, quicklook;
  int dmin = 0, dmax = 0;
  bool has_dmin = false, has_dmax = false;
  std::string ranges;                     // tiles.json of a rectification
  std::string range_source;  // empty: coarse with --ranges, one range without
  i64 range_cell = 50;
  int range_margin = 2;
  std::string algo = "sgm";
  std::string mode = "hh";
  int paths = 8;
  std::string cost = "census";
  std::string census = "9x7";
  int p1 = 0, p2 = 0;  // 0: the matcher's default
  double lr_check = 1.0;
  double uniqueness = -1;  // < 0: the matcher's default
  int speckle = -1;
  std::string simd = "auto";
  i64 tile = 500;
  i64 margin = stereo::MatcherOptions{}.path_margin;
  EngineFlags engine;
};

// "9x7" -> (9, 7).
std::pair<int, int> parse_window(const std::string& text) {
  const auto x = text.find('x');
  try {
    if (x != std::string::npos) {
      std::size_t a = 0, b = 0;
      const int w = std::stoi(text.substr(0, x), &a), h = std::stoi(text.substr(x + 1), &b);
      if (a == x && b == text.size() - x - 1) return {w, h};
    }
  } catch (const std::exception&) {
  }
  fail_input("--census '", text, "': expected WIDTHxHEIGHT, e.g. 9x7 (odd, width 3..9, height 3..7)");
}

// The matcher's options but its per-tile ranges (set_ranges()).
stereo::MatcherOptions matcher_options(const MatchFlags& f) {
  stereo::MatcherOptions o;
  o.algo = stereo::parse_matcher_algo(f.algo);
  o.dmin = f.dmin;
  o.dmax = f.dmax;
  o.range_margin = f.range_margin;
  if (f.ranges.empty()) {
    if (!f.has_dmin || !f.has_dmax)
      fail_input("match: give the disparity range with --dmin A --dmax B, or per-tile ranges with --ranges "
                 "RECT/tiles.json");
    if (!f.range_source.empty() && stereo::parse_range_source(f.range_source) != stereo::RangeSource::Coarse)
      fail_input("match: --range-source ", f.range_source, " reads a rectification plan: give --ranges RECT/tiles.json");
  }
  o.path_margin = f.margin;
  // SGM and MGM share these flags; each keeps its own defaults otherwise.
  for (stereo::SgmOptions* so : {&o.sgm, &o.mgm}) {
    so->paths = f.paths;
    so->cost = stereo::parse_sgm_cost(f.cost);
    std::tie(so->census_width, so->census_height) = parse_window(f.census);
    so->lr_max_diff = f.lr_check;
    so->simd = stereo::parse_simd_path(f.simd);
    if (f.p1 > 0) so->p1 = f.p1;
    if (f.p2 > 0) so->p2 = f.p2;
    if (f.uniqueness >= 0) so->uniqueness_ratio = f.uniqueness;
    if (f.speckle >= 0) so->speckle_max_size = f.speckle;
  }
  o.opencv.mode = stereo::parse_opencv_sgbm_mode(f.mode);
  o.opencv.lr_max_diff = f.lr_check < 0 ? -1 : static_cast<int>(std::lround(f.lr_check));
  if (f.p1 > 0) o.opencv.p1 = f.p1;
  if (f.p2 > 0) o.opencv.p2 = f.p2;
  if (f.uniqueness >= 0) o.opencv.uniqueness_ratio = static_cast<int>(std::lround(100 * f.uniqueness));
  if (f.speckle >= 0) o.opencv.speckle_window = f.speckle;
  return o;
}

// The per-tile ranges: from the plan (--ranges, coarse by default), or the
// coarse pass over [--dmin, --dmax]; explicit --dmin/--dmax stay the range
// of tiles the grid says nothing about.
void set_ranges(const MatchFlags& f, stereo::MatcherOptions& o, const RasterSource& left, const RasterSource& right,
                const StreamOptions& so) {
  const auto source = stereo::parse_range_source(f.range_source.empty() ? "coarse" : f.range_source);
  stereo::CoarseRangeSummary coarse;
  if (!f.ranges.empty()) {
    stereo::PlanRangeOptions pro;
    pro.source = source;
    pro.cell = f.range_cell;
    coarse = stereo::plan_match_ranges(o, f.ranges, pro, stereo::CoarseRangeOptions{}, left, right, so, f.out);
    if (f.has_dmin) o.dmin = f.dmin;
    if (f.has_dmax) o.dmax = f.dmax;
  } else if (!f.range_source.empty()) {
    o.ranges = stereo::coarse_disparity_ranges(left, right, o, stereo::CoarseRangeOptions{}, so, f.out, &coarse);
  }
  if (coarse.cells > 0) std::cerr << "match: " << coarse.brief() << "\n";
}

void run_match(const MatchFlags& f) {
  check_outputs({f.left, f.right, f.ranges},
                {f.out, f.right_out, f.quicklook, f.quicklook.empty() ? std::string() : f.quicklook + ".json"});
  stereo::MatcherOptions options = matcher_options(f);
  options.validate();
  const auto left = raster::open_raster(f.left);
  const auto right = raster::open_raster(f.right);
  for (const auto& [name, raster] : {std::pair{&f.left, left.get()}, std::pair{&f.right, right.get()}})
    if (raster->info().bands > 1)
      std::cerr << "match: " << *name << " has " << raster->info().bands << " bands; band 1 is matched\n";
  apply_gdal_process_settings(f.engine);
  StreamOptions so = f.engine.stream(/*uses_gdal=*/true);
  so.tile_width = so.tile_height = f.tile;
  set_ranges(f, options, *left, *right, so);
  i64 last_percent = -1;
  so.progress = [&last_percent](i64 done, i64 total) {
    const i64 percent = total > 0 ? 100 * done / total : 100;
    if (percent / 5 != last_percent / 5) {
      std::cerr << "\rmatch: " << done << "/" << total << " tiles (" << percent << " %)" << std::flush;
      last_percent = percent;
    }
  };
  const stereo::MatchSummary s =
      stereo::write_disparity(*left, *right, {f.out, f.right_out, f.quicklook}, options, so);
  std::cerr << "\n";
  std::cout << s.brief() << "\n";
}

}  // namespace

void register_match_commands(CLI::App& app) {
  auto* cmd = app.add_subcommand("match", "Dense stereo matching of a rectified pair (float32 disparity, NaN invalid)");
  auto f = std::make_shared<MatchFlags>();
  cmd->add_option("LEFT", f->left, "Rectified reference image (GDAL raster or chip)")->required();
  cmd->add_option("RIGHT", f->right, "Rectified secondary image, same rows")->required();
  cmd->add_option("OUT", f->out, "Output disparity GeoTIFF: D = x_right - x_left")->required()->check(non_empty_path());
  auto* dmin = cmd->add_option("--dmin", f->dmin, "Smallest disparity (may be negative); optional with --ranges");
  auto* dmax = cmd->add_option("--dmax", f->dmax, "Largest disparity; optional with --ranges");
  cmd->add_option("--ranges", f->ranges,
                  "Per-tile disparity ranges from a rectification plan (the tiles.json tessera rectify writes)");
  cmd->add_option("--range-source", f->range_source,
                  "Per-tile ranges measured by a coarse matching pass (coarse: the default with --ranges; "
                  "without, over --dmin..--dmax), or the plan's SIFT-match ranges (matches) or RPC bounds (rpc)");
  cmd->add_option("--range-cell", f->range_cell, "With --ranges: grid cell side, rectified pixels")
      ->capture_default_str();
  cmd->add_option("--range-margin", f->range_margin, "Disparities added on both sides of each tile's range")
      ->capture_default_str();
  cmd->add_option("--algo", f->algo, "Matcher: sgm, mgm (SGM's cost with MGM's aggregation, 8 paths) or opencv-sgbm")->capture_default_str();
  cmd->add_option("--mode", f->mode, "OpenCV StereoSGBM mode: hh, sgbm, 3way, hh4")->capture_default_str();
  cmd->add_option("--paths", f->paths, "SGM paths: 4, 8 or 16 (mgm: 8)")->capture_default_str();
  cmd->add_option("--cost", f->cost, "SGM matching cost: census or ad-grad")->capture_default_str();
  cmd->add_option("--census", f->census, "Census window WIDTHxHEIGHT (odd, up to 9x7)")->capture_default_str();
  cmd->add_option("--p1", f->p1, "Small-jump penalty (0: the matcher's default)");
  cmd->add_option("--p2", f->p2, "Large-jump penalty (0: the matcher's default)");
  cmd->add_option("--lr-check", f->lr_check, "Left-right check threshold in pixels (negative: off)")
      ->capture_default_str();
  cmd->add_option("--uniqueness", f->uniqueness, "Uniqueness ratio in [0, 1) (default: the matcher's)");
  cmd->add_option("--speckle", f->speckle, "Largest speckle removed, pixels (0: off; default: the matcher's)");
  cmd->add_option("--simd", f->simd, "SGM SIMD path: auto, portable, avx2, avx512")->capture_default_str();
  cmd->add_option("--tile", f->tile, "Tile side in pixels")->check(tile_side())->capture_default_str();
  cmd->add_option("--margin", f->margin, "Tile halo for path truncation, pixels")->capture_default_str();
  cmd->add_option("--right", f->right_out, "Also write the right-view disparity here (sgm, mgm)");
  cmd->add_option("--quicklook", f->quicklook, "Also write a colour PNG quicklook of the disparity");
  add_engine_flags(*cmd, f->engine);
  cmd->callback([f, dmin, dmax] {
    f->has_dmin = dmin->count() > 0;
    f->has_dmax = dmax->count() > 0;
    run_match(*f);
  });
}

}  // namespace tessera::app
