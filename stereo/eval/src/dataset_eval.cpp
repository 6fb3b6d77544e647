#include "tessera/stereo/dataset_eval.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <sstream>

#include "tessera/core/atomic_file.hpp"
#include "tessera/core/chip_file.hpp"
#include "tessera/core/error.hpp"
#include "tessera/core/timer.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "tessera/stereo/disparity_scores.hpp"
#include "tessera/stereo/matcher.hpp"
#include "tessera/stereo/rectified_pair.hpp"

namespace tessera::stereo {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;


// A PFM file (one band "Pf"; "PF" colour files use their first band), rows
// bottom to top, either endianness.
Image<float> read_pfm(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::string magic;
  i64 w = 0, h = 0;
  double scale = 0;
  if (!(in >> magic >> w >> h >> scale) || (magic != "Pf" && magic != "PF") || w <= 0 || h <= 0 || scale == 0)
    fail_input("evaluation: '", path.string(), "' is not a PFM file (expected 'Pf W H SCALE')");
  in.get();
  const int channels = magic == "PF" ? 3 : 1;
  std::vector<float> row(static_cast<std::size_t>(w * channels));
  Image<float> img(w, h);
  const bool swap = scale > 0;  // big endian
  for (i64 y = h - 1; y >= 0; --y) {
    if (!in.read(reinterpret_cast<char*>(row.data()), static_cast<std::streamsize>(row.size() * sizeof(float))))
      fail_input("evaluation: '", path.string(), "' ends before its ", w, " x ", h, " pixels");
    for (i64 x = 0; x < w; ++x) {
      float v = row[static_cast<std::size_t>(x * channels)];
      if (swap) {
        auto* b = reinterpret_cast<unsigned char*>(&v);
        std::swap(b[0], b[3]), std::swap(b[1], b[2]);
      }
      img(x, y) = v;
    }
  }
  return img;
}

// A submission's map of pair `id`, as float with NaN holes, or an empty image if none.
Image<float> submission_map(const Submission& s, const std::string& id) {
  if (fs::exists(s.dir / (id + ".pfm"))) return read_pfm(s.dir / (id + ".pfm"));
  if (fs::exists(s.dir / (id + ".tif"))) return raster::read_image<float>(s.dir / (id + ".tif"));
  if (fs::exists(s.dir / (id + ".png"))) {
    Image<float> png = raster::read_image<float>(s.dir / (id + ".png"));
    for (i64 y = 0; y < png.height(); ++y)
      for (i64 x = 0; x < png.width(); ++x) png(x, y) = png(x, y) == 0 ? NAN : png(x, y) / 256.0f;
    return png;
  }
  return {};
}

struct Pooled {
  DisparityScores all, buildings;
  double sum_pair_bad1 = 0;
  int pairs = 0;
};

json scores_row(const DisparityEvaluation& e) {
  json j = {{"all", e.all.to_json()}};
  j["buildings"] = e.has_mask ? e.buildings.to_json() : json(nullptr);
  return j;
}

// Figure 10 as SVG: per bin, one bar per matcher of pooled bad-1.
std::string figure10(const std::vector<std::string>& matchers, const std::vector<std::string>& bins,
                     const std::map<std::string, std::map<std::string, Pooled>>& pooled) {
  const int bar = 18, gap = 30, left = 60, top = 40, height = 260;
  const int width = left + static_cast<int>(bins.size()) * (static_cast<int>(matchers.size()) * bar + gap) + 160;
  const char* colours[] = {"#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b"};
  std::ostringstream o;
  o << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << width << "\" height=\"" << top + height + 60 << "\">\n"
    << "<text x=\"" << left << "\" y=\"20\" font-family=\"sans-serif\" font-size=\"14\">bad-1 (holes as errors) by time "
       "difference (days)</text>\n";
  for (int k = 0; k <= 4; ++k) {
    const int y = top + height - k * height / 4;
    o << "<line x1=\"" << left << "\" y1=\"" << y << "\" x2=\"" << width - 160 << "\" y2=\"" << y
      << "\" stroke=\"#ccc\"/><text x=\"" << left - 8 << "\" y=\"" << y + 4
      << "\" font-family=\"sans-serif\" font-size=\"11\" text-anchor=\"end\">" << k * 25 << "%</text>\n";
  }
  int x = left + gap / 2;
  for (const std::string& b : bins) {
    for (std::size_t m = 0; m < matchers.size(); ++m) {
      const auto it = pooled.at(matchers[m]).find(b);
      const double v = it == pooled.at(matchers[m]).end() ? 0.0 : it->second.all.bad(1);
      const int h = static_cast<int>(std::lround(v * height));
      o << "<rect x=\"" << x << "\" y=\"" << top + height - h << "\" width=\"" << bar - 2 << "\" height=\"" << h
        << "\" fill=\"" << colours[m % 6] << "\"><title>" << matchers[m] << " " << b << ": " << v << "</title></rect>\n";
      x += bar;
    }
    o << "<text x=\"" << x - static_cast<int>(matchers.size()) * bar / 2 << "\" y=\"" << top + height + 18
      << "\" font-family=\"sans-serif\" font-size=\"12\" text-anchor=\"middle\">" << b << "</text>\n";
    x += gap;
  }
  for (std::size_t m = 0; m < matchers.size(); ++m)
    o << "<rect x=\"" << width - 150 << "\" y=\"" << top + 20 * static_cast<int>(m) << "\" width=\"12\" height=\"12\" fill=\""
      << colours[m % 6] << "\"/><text x=\"" << width - 132 << "\" y=\"" << top + 11 + 20 * static_cast<int>(m)
      << "\" font-family=\"sans-serif\" font-size=\"12\">" << matchers[m] << "</text>\n";
  o << "</svg>\n";
  return o.str();
}


// The counts a bin pools, exactly (the JSON of DisparityScores gives ratios).
json raw_counts(const DisparityScores& d) {
  return {{"evaluated", d.evaluated}, {"valid", d.valid}, {"over_1", d.over_1}, {"over_2", d.over_2}, {"sum_abs", d.sum_abs}};
}
DisparityScores counts_from(const json& j) {
  DisparityScores d;
  d.evaluated = j.at("evaluated").get<i64>(), d.valid = j.at("valid").get<i64>();
  d.over_1 = j.at("over_1").get<i64>(), d.over_2 = j.at("over_2").get<i64>();
  d.sum_abs = j.at("sum_abs").get<double>();
  return d;
}

// The pair's entry of the dataset's pairs.json.
json pair_meta(const fs::path& dataset_dir, const std::string& pair_id) {
  const json pairs = read_json_file(dataset_dir / "pairs.json", " (a tessera export dataset has it)");
  for (const json& meta : pairs)
    if (meta.value("id", std::string()) == pair_id) return meta;
  fail_input("evaluation: ", (dataset_dir / "pairs.json").string(), " has no pair '", pair_id, "'");
}

}  // namespace

json PairEvaluation::to_json() const {
  return {{"format", "tessera-pair-evaluation"}, {"version", 1}, {"pair", pair}, {"rows", rows},
          {"csv", csv},                          {"pooled", pooled}, {"submission_missing", submission_missing}};
}

PairEvaluation PairEvaluation::from_json(const json& j) {
  PairEvaluation e;
  e.pair = j.at("pair").get<std::string>();
  e.rows = j.at("rows");
  e.csv = j.at("csv").get<std::string>();
  e.pooled = j.at("pooled");
  e.submission_missing = j.at("submission_missing").get<i64>();
  return e;
}

PairEvaluation read_pair_evaluation(const fs::path& file) {
  const json j = read_json_file(file, " (the evaluation of one pair writes it)");
  try {
    if (j.is_object() && j.value("format", std::string()) == "tessera-pair-evaluation") return PairEvaluation::from_json(j);
  } catch (const json::exception&) {
  }
  fail_input("evaluation: ", file.string(), " is not a pair evaluation: evaluate the pair again");
}

PairEvaluation evaluate_dataset_pair(const fs::path& dataset_dir, const std::string& pair_id, const fs::path& scratch_dir,
                                     const DatasetEvalOptions& options) {
  for (const std::string& m : options.matchers) parse_matcher_algo(m);  // InputError naming the choices
  const json meta = pair_meta(dataset_dir, pair_id);
  const std::string id = pair_id;
  const fs::path dir = dataset_dir / id;
  const auto truth = raster::GdalSource::open(dir / "disp_ref.tif");
  std::unique_ptr<RasterSource> mask;
  if (fs::exists(dir / "mask_ref.png")) mask = raster::GdalSource::open(dir / "mask_ref.png");
  const json days = meta["time_difference_days"];
  const std::string bin = days.is_number() ? time_difference_bin(days.get<double>()) : "unknown";
  PairEvaluation r;
  r.pair = id;
  r.rows = json::array();
  r.pooled = json::array();
  std::ostringstream csv;
  DisparityEvalOptions eo;
  eo.stream = options.stream;
  auto score = [&](const std::string& name, const RasterSource& disparity, double sign) {
    eo.sign = sign;
    const DisparityEvaluation e = evaluate_disparity(disparity, *truth, mask.get(), eo);
    r.pooled.push_back({{"matcher", name}, {"bin", bin}, {"all", raw_counts(e.all)}, {"buildings", raw_counts(e.buildings)}});
    json row = {{"pair", id}, {"matcher", name}, {"time_difference_days", days}, {"bin", bin},
                {"rectification_error_px", meta["rectification_error_px"]}};
    row.update(scores_row(e));
    r.rows.push_back(row);
    csv << id << "," << name << "," << (days.is_number() ? std::to_string(days.get<double>()) : "") << "," << bin << ","
        << e.all.bad(1) << "," << e.all.bad(2) << "," << e.all.density() << "," << e.all.mae() << ","
        << (e.has_mask ? std::to_string(e.buildings.bad(1)) : "") << ","
        << (e.has_mask ? std::to_string(e.buildings.density()) : "") << "," << e.all.evaluated << "\n";
  };
  if (!options.matchers.empty()) {
    const auto left = raster::GdalSource::open(dir / "ref.tif"), right = raster::GdalSource::open(dir / "sec.tif");
    const double dmin = meta["disparity_range_px"][0], dmax = meta["disparity_range_px"][1];
    fs::create_directories(scratch_dir);
    for (const std::string& m : options.matchers) {
      MatcherOptions mo;
      mo.algo = parse_matcher_algo(m);
      mo.dmin = static_cast<int>(std::floor(dmin)) - options.range_margin_px;
      mo.dmax = static_cast<int>(std::ceil(dmax)) + options.range_margin_px;
      // On disk, not in memory: the matcher takes the whole budget, and a
      // 5000^2 AOI's disparity is another 100+ MiB.
      ChipInfo info;
      info.width = left->info().width, info.height = left->info().height, info.type = PixelType::F32;
      const auto disparity = ChipFile::create_scratch(scratch_dir / (id + ".json"), "disparity-" + m, info);
      match_rasters(*left, *right, *disparity, nullptr, mo, options.stream);
      score(m, *disparity, 1.0);
    }
  }
  for (const Submission& s : options.submissions) {
    Image<float> map = submission_map(s, id);
    if (map.rect().empty()) {
      ++r.submission_missing;
      map = Image<float>(truth->info().width, truth->info().height, NAN);
    }
    std::vector<Image<float>> band;
    band.push_back(std::move(map));
    const ImageRaster<float> src(std::move(band));
    score(s.name, src, s.sign);
  }
  r.csv = csv.str();
  return r;
}

DatasetEvalSummary pool_dataset_evaluation(const fs::path& dataset_dir, const std::vector<PairEvaluation>& evaluated,
                                           const fs::path& out_dir, const DatasetEvalOptions& options) {
  const Stopwatch timer;
  if (out_dir.empty()) fail_input("evaluation: the output folder is empty: name one");
  const json pairs = read_json_file(dataset_dir / "pairs.json", " (a tessera export dataset has it)");
  std::vector<std::string> names = options.matchers;
  for (const Submission& s : options.submissions) names.push_back(s.name);
  std::map<std::string, std::map<std::string, Pooled>> pooled;
  json rows = json::array();
  std::string csv = "pair,matcher,time_difference_days,bin,bad1,bad2,density,mae,buildings_bad1,buildings_density,evaluated\n";
  i64 missing = 0;
  if (evaluated.size() != pairs.size())
    fail_input("evaluation: ", evaluated.size(), " pairs evaluated, the dataset ", (dataset_dir / "pairs.json").string(),
               " has ", pairs.size());
  for (std::size_t k = 0; k < evaluated.size(); ++k) {
    const PairEvaluation& e = evaluated[k];
    if (e.pair != pairs[k].value("id", std::string()))
      fail_input("evaluation: pair ", k, " evaluated is '", e.pair, "', the dataset's is '", pairs[k].value("id", std::string()), "'");
    for (const json& p : e.pooled) {
      const std::string name = p.at("matcher").get<std::string>();
      if (std::find(names.begin(), names.end(), name) == names.end())
        fail_input("evaluation: pair ", e.pair, " was evaluated with '", name, "', not one of these options' matchers");
      Pooled& bin = pooled[name][p.at("bin").get<std::string>()];
      const DisparityScores all = counts_from(p.at("all"));
      bin.all += all, bin.buildings += counts_from(p.at("buildings")), bin.sum_pair_bad1 += all.bad(1), ++bin.pairs;
    }
    for (const json& row : e.rows) rows.push_back(row);
    csv += e.csv;
    missing += e.submission_missing;
  }
  std::vector<std::string> bins = {"<25", "25-100", "100-250", ">250", "unknown"};
  json by_bin = json::object();
  for (const std::string& name : names) {
    json per = json::object();
    for (const std::string& b : bins) {
      const auto it = pooled[name].find(b);
      if (it == pooled[name].end()) continue;
      const Pooled& p = it->second;
      per[b] = {{"pairs", p.pairs}, {"all", p.all.to_json()}, {"buildings", p.buildings.to_json()},
                {"mean_pair_bad1", p.sum_pair_bad1 / p.pairs}};
    }
    by_bin[name] = per;
  }
  std::vector<std::string> used_bins;
  for (const std::string& b : bins)
    for (const std::string& name : names)
      if (pooled[name].count(b)) {
        used_bins.push_back(b);
        break;
      }
  fs::create_directories(out_dir);
  DatasetEvalSummary s;
  s.report = {{"format", "tessera-evaluation"},
              {"version", 1},
              {"dataset", dataset_dir.string()},
              {"pairs", pairs.size()},
              {"matchers", names},
              {"submission_pairs_missing", missing},
              {"per_pair", rows},
              {"by_time_difference", by_bin},
              {"convention", "holes count as errors in bad1/bad2 (density beside); pooled over a bin's truth pixels"}};
  write_file_atomically(out_dir / "eval.json", s.report.dump(2) + "\n");
  write_file_atomically(out_dir / "eval.csv", csv);
  write_file_atomically(out_dir / "figure10.svg", figure10(names, used_bins, pooled));
  s.seconds = timer.seconds();
  return s;
}

DatasetEvalSummary evaluate_dataset(const fs::path& dataset_dir, const fs::path& out_dir,
                                    const DatasetEvalOptions& options) {
  const Stopwatch timer;
  if (out_dir.empty()) fail_input("evaluation: the output folder is empty: name one");
  for (const std::string& m : options.matchers) parse_matcher_algo(m);
  const json pairs = read_json_file(dataset_dir / "pairs.json", " (a tessera export dataset has it)");
  std::vector<PairEvaluation> evaluated;
  for (const json& meta : pairs) evaluated.push_back(evaluate_dataset_pair(dataset_dir, meta["id"], out_dir, options));
  DatasetEvalSummary s = pool_dataset_evaluation(dataset_dir, evaluated, out_dir, options);
  s.seconds = timer.seconds();
  return s;
}

}  // namespace tessera::stereo
