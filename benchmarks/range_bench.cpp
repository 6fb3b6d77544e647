// range_bench RUN_DIR [--repeats N] [--threads T] [--sources coarse,matches,rpc]
//     [--factor F --cell C --halo H --trim T --min-valid V --margin M]  (CoarseRangeOptions)
//     [--cells]  (each cell with true disparities outside its range, on stderr)
//
// The per-tile disparity ranges of a pipeline run's pairs, source against
// source, as the match stage uses them (its defaults: SGM, 8 paths, census,
// LR check 1, range_margin 2, tiles of 500): for every pair of
// RUN_DIR/pairs/ and every source (alternating, `repeats` times), the ranges
// (plan_match_ranges(), the coarse pass included) and the match are timed;
// then the tiles' range widths, the density, SGM's bad-1/bad-2 against the
// run's ground truth (truth/disp_ref.tif, holes as errors), and how many
// true disparities fall outside their cell's range and their tile's range
// (each widened by range_margin, as the matcher widens them), counted where
// a match can exist (the left pixel is image, its true match an image pixel
// of the right); and, against the RPC bound's run, the truth pixels within
// 1 px there and not with this source (lost) and the reverse (gained). One JSON line
// per pair and source; the median seconds over the repeats.
// A measurement, not a test: it reads a finished run (`tessera demo`).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "tessera/core/tile_grid.hpp"
#include "tessera/core/timer.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "tessera/stereo/coarse_ranges.hpp"
#include "tessera/stereo/disparity_scores.hpp"

namespace fs = std::filesystem;
using namespace tessera;
using namespace tessera::stereo;

namespace {

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

struct Outside {
  i64 truth = 0, cell = 0, tile = 0;
  double worst_px = 0;  // farthest a true disparity lies outside its tile's range
};

// Truth pixels where a match can exist: the left pixel is image and its
// true match lands on an image pixel of the right.
Image<float> matchable_truth(const Image<float>& truth, const Image<float>& left, const Image<float>& right) {
  Image<float> out(truth.width(), truth.height());
  for (i64 y = 0; y < truth.height(); ++y)
    for (i64 x = 0; x < truth.width(); ++x) {
      const float d = truth(x, y);
      const i64 q = std::isfinite(d) ? static_cast<i64>(std::lround(double(x) + d)) : -1;
      out(x, y) = std::isfinite(left(x, y)) && q >= 0 && q < right.width() && std::isfinite(right(q, y))
                      ? d
                      : std::numeric_limits<float>::quiet_NaN();
    }
  return out;
}

// With `cells`: every cell holding true disparities outside its range, on stderr.
Outside truth_outside(const MatcherOptions& o, const Image<float>& truth, i64 tile_side, const std::string& cells) {
  Outside out;
  if (!cells.empty() && o.ranges.is_set()) {
    const auto& g = o.ranges;
    for (i64 r = 0; r < g.rows(); ++r)
      for (i64 c = 0; c < g.cols(); ++c) {
        const DisparityRange cr = g.at(c, r).widened(o.range_margin);
        float lo = 1e9, hi = -1e9; i64 n = 0, bad = 0, below = 0;
        for (i64 y = r * g.cell(); y < std::min((r + 1) * g.cell(), truth.height()); ++y)
          for (i64 x = c * g.cell(); x < std::min((c + 1) * g.cell(), truth.width()); ++x) {
            const float d = truth(x, y);
            if (!std::isfinite(d)) continue;
            ++n; lo = std::min(lo, d); hi = std::max(hi, d);
            if (d < cr.min || d > cr.max) { ++bad; below += d < cr.min; }
          }
        if (bad) std::cerr << cells << " cell " << c << "," << r << " range [" << cr.min << "," << cr.max << "] truth [" << lo << "," << hi << "] n " << n << " bad " << bad << " below " << below << "\n";
      }
  }
  const i64 w = truth.width(), h = truth.height();
  const TileGrid grid(w, h, tile_side, o.path_margin);
  for (i64 id = 0; id < grid.size(); ++id) {
    const Tile t = grid.tile(id);
    const DisparityRange tr = o.tile_range(t.read);
    for (i64 y = t.core.y; y < t.core.bottom(); ++y)
      for (i64 x = t.core.x; x < t.core.right(); ++x) {
        const float d = truth(x, y);
        if (!std::isfinite(d)) continue;
        ++out.truth;
        DisparityRange cr{o.dmin, o.dmax};
        if (o.ranges.is_set()) {
          const DisparityRange c = o.ranges.at(x / o.ranges.cell(), y / o.ranges.cell());
          if (!c.empty()) cr = c.widened(o.range_margin);
        }
        out.cell += d < float(cr.min) || d > float(cr.max);
        if (d < float(tr.min) || d > float(tr.max)) {
          ++out.tile;
          out.worst_px = std::max(out.worst_px, double(std::max(float(tr.min) - d, d - float(tr.max))));
        }
      }
  }
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::cerr << "usage: range_bench RUN_DIR [--repeats N] [--threads T] [--sources coarse,matches,rpc]\n";
    return 2;
  }
  const fs::path run = argv[1];
  int repeats = 3, threads = 2;
  CoarseRangeOptions coarse;
  bool cells = false;
  std::vector<std::string> sources{"matches", "rpc", "coarse"};
  for (int i = 2; i < argc; ++i) {
    const std::string k = argv[i];
    if (k == "--cells") {
      cells = true;
      continue;
    }
    if (i + 1 == argc) {
      std::cerr << "range_bench: " << k << " needs a value\n";
      return 2;
    }
    const std::string v = argv[++i];
    if (k == "--repeats") repeats = std::stoi(v);
    else if (k == "--threads") threads = std::stoi(v);
    else if (k == "--factor") coarse.factor = std::stoi(v);
    else if (k == "--cell") coarse.cell = std::stoi(v);
    else if (k == "--halo") coarse.halo = std::stoi(v);
    else if (k == "--trim") coarse.trim = std::stod(v);
    else if (k == "--min-valid") coarse.min_valid = std::stod(v);
    else if (k == "--margin") coarse.margin = std::stoi(v);
    else if (k == "--sources") {
      sources.clear();
      std::stringstream ss(v);
      for (std::string s; std::getline(ss, s, ',');) sources.push_back(s);
    } else {
      std::cerr << "range_bench: unknown option " << k << "\n";
      return 2;
    }
  }
  std::vector<fs::path> pairs;
  for (const auto& e : fs::directory_iterator(run / "pairs"))
    if (fs::exists(e.path() / "rect" / "tiles.json") && fs::exists(e.path() / "truth" / "disp_ref.tif"))
      pairs.push_back(e.path());
  std::sort(pairs.begin(), pairs.end());
  try {
    for (const fs::path& p : pairs) {
      const auto left = raster::open_raster(p / "rect" / "ref_rect.tif");
      const auto right = raster::open_raster(p / "rect" / "sec_rect.tif");
      const auto truth_src = raster::open_raster(p / "truth" / "disp_ref.tif");
      const Image<float> truth =
          matchable_truth(raster::read_image<float>(p / "truth" / "disp_ref.tif"),
                          raster::read_image<float>(p / "rect" / "ref_rect.tif"),
                          raster::read_image<float>(p / "rect" / "sec_rect.tif"));
      const RasterInfo li = left->info();
      std::vector<std::vector<double>> seconds(sources.size()), range_seconds(sources.size());
      std::vector<MatchSummary> last(sources.size());
      std::vector<CoarseRangeSummary> last_coarse(sources.size());
      std::vector<MatcherOptions> last_options(sources.size());
      std::vector<DisparityScores> scores(sources.size());
      std::vector<Image<float>> disparities(sources.size());
      for (int rep = 0; rep < repeats; ++rep)
        for (std::size_t k = 0; k < sources.size(); ++k) {
          MatcherOptions o;
          StreamOptions so;
          so.threads = threads;
          so.tile_width = so.tile_height = 500;
          PlanRangeOptions pro;
          pro.source = parse_range_source(sources[k]);
          ImageRaster<float> disp(li.width, li.height, 1);
          const Stopwatch watch;
          const CoarseRangeSummary cs =
              plan_match_ranges(o, p / "rect" / "tiles.json", pro, coarse, *left, *right, so,
                                fs::temp_directory_path() / "range_bench.tif");
          range_seconds[k].push_back(watch.seconds());
          const MatchSummary ms = match_rasters(*left, *right, disp, nullptr, o, so);
          seconds[k].push_back(watch.seconds());
          if (rep + 1 == repeats) {
            last[k] = ms;
            last_coarse[k] = cs;
            last_options[k] = o;
            DisparityEvalOptions eo;
            eo.stream = so;
            scores[k] = evaluate_disparity(disp, *truth_src, nullptr, eo).all;
            disparities[k] = disp.band(0).clone();
          }
        }
      // Against the RPC bound's run (every height of the scene searched):
      // truth pixels it gets within 1 px that this source does not (lost),
      // and the reverse (gained).
      const auto rpc = std::find(sources.begin(), sources.end(), "rpc");
      const auto within_1px = [&](const Image<float>& d, i64 x, i64 y) {
        return std::isfinite(d(x, y)) && std::abs(d(x, y) - truth(x, y)) <= 1.0f;
      };
      for (std::size_t k = 0; k < sources.size(); ++k) {
        const MatchSummary& s = last[k];
        i64 lost = -1, gained = -1;
        if (rpc != sources.end()) {
          const Image<float>& r = disparities[std::size_t(rpc - sources.begin())];
          lost = gained = 0;
          for (i64 y = 0; y < truth.height(); ++y)
            for (i64 x = 0; x < truth.width(); ++x) {
              if (!std::isfinite(truth(x, y))) continue;
              const bool a = within_1px(r, x, y), b = within_1px(disparities[k], x, y);
              lost += a && !b;
              gained += b && !a;
            }
        }
        const Outside out = truth_outside(last_options[k], truth, 500, cells ? p.filename().string() + " " + sources[k] : "");
        nlohmann::json j = {
            {"pair", p.filename().string()},
            {"source", sources[k]},
            {"size", {li.width, li.height}},
            {"tiles", s.ranges.tiles},
            {"tile_width_mean", s.ranges.mean},
            {"tile_width_area_weighted", s.ranges.mean_weighted},
            {"tile_width_max", s.ranges.widest},
            {"tile_width_min", s.ranges.narrowest},
            {"fallback_tiles", s.ranges.fallback_tiles},
            {"envelope", {s.ranges.envelope.min, s.ranges.envelope.max}},
            {"seconds_median", median(seconds[k])},
            {"range_seconds_median", median(range_seconds[k])},
            {"seconds_all", seconds[k]},
            {"density_frame", double(s.valid) / double(li.width * li.height)},
            {"truth_pixels", scores[k].evaluated},
            {"density_truth", scores[k].density()},
            {"bad1", scores[k].bad(1)},
            {"bad2", scores[k].bad(2)},
            {"mae", scores[k].mae()},
            {"truth_outside_cell", out.cell},
            {"truth_outside_tile", out.tile},
            {"truth_outside_tile_worst_px", out.worst_px},
            {"vs_rpc_lost", lost},
            {"vs_rpc_gained", gained}};
        if (last_coarse[k].cells > 0)
          j["coarse"] = {{"cells", last_coarse[k].cells},
                         {"measured", last_coarse[k].measured},
                         {"fallback", last_coarse[k].fallback},
                         {"no_image", last_coarse[k].no_image},
                         {"mean_cell_width", last_coarse[k].mean_cell_width},
                         {"seconds", last_coarse[k].seconds}};
        std::cout << j.dump() << std::endl;
      }
    }
  } catch (const std::exception& e) {
    std::cerr << "range_bench: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
