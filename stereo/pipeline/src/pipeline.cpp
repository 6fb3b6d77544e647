#include "tessera/stereo/pipeline.hpp"

#include <unistd.h>

#include <algorithm>
#include <array>
#include <optional>
#include <chrono>
#include <ctime>
#include <fstream>
#include <iomanip>
#include <map>
#include <sstream>

#include "report_html.hpp"
#include "stage_manifest.hpp"
#include "tessera/core/atomic_file.hpp"
#include "tessera/core/error.hpp"
#include "tessera/core/timer.hpp"
#include "tessera/raster/aoi_polygon.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "tessera/raster/remap.hpp"
#include "tessera/stereo/coarse_ranges.hpp"
#include "tessera/stereo/dataset.hpp"
#include "tessera/stereo/dataset_eval.hpp"
#include "tessera/stereo/exact_truth.hpp"
#include "tessera/stereo/hillshade.hpp"
#include "tessera/stereo/toa.hpp"
#include "tessera/stereo/rectified_pair.hpp"
#include "tessera/stereo/truth_masks.hpp"

namespace tessera::stereo {

namespace fs = std::filesystem;
using nlohmann::json;
using pipeline_detail::DigestCache;
using pipeline_detail::FileRecord;
using pipeline_detail::StageManifest;

const std::vector<std::string>& pipeline_stages() {
  static const std::vector<std::string> all = {"chips", "toa",   "keypoints", "adjust", "pairs", "rectify", "match",
                                               "dsm",   "fuse",  "align",     "truth",  "export", "score", "eval",
                                               "report"};
  return all;
}

namespace {

// A selected pair as the later stages need it.
struct PairJob {
  std::string id;
  const AoiImage* reference = nullptr;
  const AoiImage* secondary = nullptr;
  fs::path dir;  // pairs/<id>
  double expected_span_px = 0;  // the pair selection's expected disparity span
};

fs::path jobs_path(const fs::path& out_dir) { return out_dir / "jobs.jsonl"; }

// What one stage of one item needs from the runner.
struct StageCall {
  std::string stage, item;
  int index = 0, count = 1;
  json options;
  std::vector<fs::path> inputs;
  std::vector<fs::path> owned;  // files and folders the stage writes (removed before it runs)
  // Runs the stage; returns its figures. Its outputs: every file of `owned`.
  std::function<json()> body;
};

class Runner {
 public:
  Runner(const PipelineConfig& config, const PipelineOptions& options)
      : config_(config), options_(options), out_(fs::absolute(options.out_dir)), digests_(out_) {
    const auto& stages = pipeline_stages();
    const auto position = [&](const std::string& name, int fallback) {
      if (name.empty()) return fallback;
      const auto it = std::find(stages.begin(), stages.end(), name);
      if (it == stages.end()) {
        std::ostringstream known;
        for (const auto& s : stages) known << (known.tellp() ? ", " : "") << s;
        fail_input("run: no stage '", name, "' (stages: ", known.str(), ")");
      }
      return int(it - stages.begin());
    };
    from_ = position(options.from, int(stages.size()));  // unset: nothing is forced
    to_ = position(options.to, int(stages.size()) - 1);
    if (!options.from.empty() && from_ > to_) fail_input("run: --from ", options.from, " comes after --to ", options.to);
  }

  PipelineSummary run() {
    const Stopwatch watch;
    const bool lead = options_.share.rank == 0;
    check_inputs_exist();
    if (lead) {
      fs::create_directories(out_ / "manifests");
      // Before any other rank starts (the barrier below): a temporary file
      // of a process on another machine would look stale here.
      remove_stale_temporaries(out_);
      write_file_atomically(out_ / "config.json", config_.to_json().dump(2) + "\n");
    }
    open_log(lead ? out_ / "log.jsonl" : out_ / "logs" / ("rank-" + std::to_string(options_.share.rank) + ".jsonl"));
    barrier();

    images_ = config_.images;
    if (!config_.scenes.empty()) {
      if (lead && enabled("chips")) stage_chips();
      barrier();
      images_ = read_chips();
    }
    const int n_images = int(images_.size());
    if (config_.toa.enabled && enabled("toa")) {
      for_claimed(n_images, {}, [&](int i) { stage_toa(images_[std::size_t(i)], i, n_images); });
      barrier();
    }
    if (config_.toa.enabled)
      for (AoiImage& image : images_) image.image = toa_path(image);
    if (enabled("keypoints")) {
      for_claimed(n_images, {}, [&](int i) { stage_keypoints(images_[std::size_t(i)], i, n_images); });
      barrier();
    }
    if (lead && enabled("adjust") && config_.adjust.enabled) stage_adjust();
    if (lead && enabled("pairs")) stage_pairs();
    barrier();
    const std::vector<PairJob> pairs = read_pairs();
    const int n_pairs = int(pairs.size());
    // Shared out: the pairs largest first (one process: in pairs.json's order).
    const std::vector<int> order = options_.share.ranks == 1 ? std::vector<int>{} : by_cost(pair_costs(pairs));
    if (options_.share.ranks == 1) {
      // One process: stage by stage (one progress bar per stage).
      if (enabled("rectify"))
        for (int i = 0; i < n_pairs; ++i) stage_rectify(pairs[std::size_t(i)], i, n_pairs);
      if (enabled("match"))
        for (int i = 0; i < n_pairs; ++i) stage_match(pairs[std::size_t(i)], i, n_pairs);
      if (enabled("dsm"))
        for (int i = 0; i < n_pairs; ++i) stage_dsm(pairs[std::size_t(i)], i, n_pairs);
    } else if (enabled("rectify")) {
      // Shared: a pair's three stages are one item (its files stay on one machine's cache).
      for_claimed(n_pairs, order, [&](int i) {
        const PairJob& p = pairs[std::size_t(i)];
        stage_rectify(p, i, n_pairs);
        if (enabled("match")) stage_match(p, i, n_pairs);
        if (enabled("dsm")) stage_dsm(p, i, n_pairs);
      });
      barrier();
    }
    if (lead && enabled("fuse")) stage_fuse(pairs);
    if (lead && enabled("align")) stage_align();
    barrier();
    // A per-pair stage of one item per pair, shared out (largest first when shared).
    const auto each_pair = [&](const char* stage, void (Runner::*run_one)(const PairJob&, int, int)) {
      if (!enabled(stage)) return;
      for_claimed(n_pairs, order, [&](int i) { (this->*run_one)(pairs[std::size_t(i)], i, n_pairs); });
      barrier();
    };
    each_pair("truth", &Runner::stage_truth);
    if (lead && enabled("export")) stage_export(pairs);
    barrier();
    each_pair("score", &Runner::stage_score);
    if (lead && enabled("eval")) stage_eval(pairs);
    if (lead && enabled("report")) stage_report(pairs);
    // Again at the end: a process of an earlier run that was still dying when
    // this one started (an MPI job's killed ranks can outlive mpirun) has
    // gone by now; every rank has finished its items.
    if (lead) remove_stale_temporaries(out_);

    summary_.seconds = watch.seconds();
    log({{"event", "end"}, {"ran", summary_.ran}, {"skipped", summary_.skipped}, {"seconds", summary_.seconds}});
    return summary_;
  }

  // Job `k` of the job list alone (PipelineOptions::job): its prerequisites
  // are checked, not run.
  PipelineSummary run_job(int k) {
    const Stopwatch watch;
    const std::vector<PipelineJob> jobs = read_pipeline_jobs(out_);
    if (k >= int(jobs.size()))
      fail_input("run --job ", k, ": ", jobs_path(out_).string(), " lists ", jobs.size(), " jobs (0 to ",
                 int(jobs.size()) - 1, ")");
    const PipelineJob& job = jobs[std::size_t(k)];
    check_inputs_exist();
    open_log(out_ / "logs" / ("job-" + std::to_string(k) + ".jsonl"));
    log({{"event", "job"}, {"job", k}, {"pair", job.pair}, {"stages", job.stages}});
    images_ = config_.images;
    if (!config_.scenes.empty()) images_ = read_chips();
    if (config_.toa.enabled)
      for (AoiImage& image : images_) image.image = toa_path(image);
    std::ostringstream what;
    what << "run --job " << k << " (";
    for (std::size_t i = 0; i < job.stages.size(); ++i) what << (i ? ", " : "") << job.stages[i];
    what << " of " << job.pair << ")";
    const std::vector<PairJob> pairs = read_pairs();
    const auto it = std::find_if(pairs.begin(), pairs.end(), [&](const PairJob& p) { return p.id == job.pair; });
    if (it == pairs.end())
      fail_input(what.str(), ": ", (out_ / "pairs.json").string(), " has no pair ", job.pair,
                 ": the pairs changed after tessera plan wrote ", jobs_path(out_).string(), "; plan again");
    const std::string config = config_.source.string(), out = options_.out_dir.string();
    if (job.after == "pairs") {
      require_ = what.str() + " needs the stages up to pairs up to date: run `tessera plan " + config + " --out " + out +
                 "` first";
      stage_pairs();
    } else if (job.after == "align") {
      require_ = what.str() + " needs fuse and align up to date: after every pair job, run `tessera run " + config +
                 " --out " + out + " --to align`";
      stage_fuse(pairs);
      stage_align();
    } else if (job.after == "export") {
      require_ = what.str() + " needs the export up to date: after every truth job, run `tessera run " + config +
                 " --out " + out + " --to export`";
      stage_export(pairs);
    } else {
      fail_input(jobs_path(out_).string(), ": job ", k, " comes after '", job.after, "' (pairs, align or export)");
    }
    require_.clear();
    // Only this job writes in its pair's folder: what a killed job left there goes.
    if (fs::exists(it->dir)) remove_stale_temporaries(it->dir);
    const int index = int(it - pairs.begin()), count = int(pairs.size());
    for (const std::string& stage : job.stages) {
      if (stage == "rectify") stage_rectify(*it, index, count);
      else if (stage == "match") stage_match(*it, index, count);
      else if (stage == "dsm") stage_dsm(*it, index, count);
      else if (stage == "truth") stage_truth(*it, index, count);
      else if (stage == "score") stage_score(*it, index, count);
      else fail_input(jobs_path(out_).string(), ": job ", k, " has stage '", stage, "', not a per-pair stage");
    }
    summary_.seconds = watch.seconds();
    log({{"event", "end"}, {"ran", summary_.ran}, {"skipped", summary_.skipped}, {"seconds", summary_.seconds}});
    return summary_;
  }

  // The job list after the stages up to pairs (plan_pipeline): every pair's
  // rectify + match + dsm, then every pair's truth, then every pair's score,
  // largest first in each.
  std::vector<PipelineJob> jobs() {
    images_ = config_.images;
    if (!config_.scenes.empty()) images_ = read_chips();
    if (config_.toa.enabled)
      for (AoiImage& image : images_) image.image = toa_path(image);
    const std::vector<PairJob> pairs = read_pairs();
    const std::vector<double> costs = pair_costs(pairs);
    const std::vector<int> order = by_cost(costs);
    std::vector<PipelineJob> list;
    for (const auto& [stages, after] : {std::pair<std::vector<std::string>, std::string>{{"rectify", "match", "dsm"}, "pairs"},
                                        {{"truth"}, "align"},
                                        {{"score"}, "export"}})
      for (const int i : order) {
        PipelineJob j;
        j.job = int(list.size());
        j.pair = pairs[std::size_t(i)].id;
        j.stages = stages;
        j.after = after;
        j.cost = costs[std::size_t(i)];
        list.push_back(j);
      }
    return list;
  }

 private:
  void open_log(const fs::path& path) {
    fs::create_directories(path.parent_path());
    log_.open(path, std::ios::app);
    if (!log_) fail_input(path.string(), ": cannot open the run's log for appending");
    log({{"event", "run"}, {"config", config_.source.string()}, {"out", out_.string()}, {"rank", options_.share.rank},
         {"ranks", options_.share.ranks}});
  }

  void barrier() {
    if (options_.share.barrier) options_.share.barrier();
  }
  // Calls each(i) for every item i of a new group of `count` that this
  // process claims (PipelineShare::claim), taken in `order` (empty: 0, 1, ...).
  void for_claimed(int count, const std::vector<int>& order, const std::function<void(int)>& each) {
    const int group = groups_++;
    int next = 0;
    for (;;) {
      const int k = options_.share.claim ? options_.share.claim(group, count) : (next < count ? next++ : -1);
      if (k < 0) break;
      each(order.empty() ? k : order[std::size_t(k)]);
    }
  }
  // A pair's expected cost: its reference's pixels times the disparities a
  // matcher searches (the selection's expected span and a margin).
  double pair_cost(const PairJob& p) const {
    const RasterInfo info = raster::GdalSource::open(p.reference->image)->info();
    return double(info.width) * double(info.height) * (p.expected_span_px + 64);
  }
  std::vector<double> pair_costs(const std::vector<PairJob>& pairs) const {
    std::vector<double> cost;
    for (const PairJob& p : pairs) cost.push_back(pair_cost(p));
    return cost;
  }
  // The pairs' indices, largest expected cost first (ties in pairs.json's order).
  static std::vector<int> by_cost(const std::vector<double>& cost) {
    std::vector<int> order(cost.size());
    for (std::size_t i = 0; i < order.size(); ++i) order[i] = int(i);
    std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return cost[std::size_t(a)] > cost[std::size_t(b)]; });
    return order;
  }

  // Before anything is written: every file the configuration names.
  void check_inputs_exist() const {
    const auto check = [&](const fs::path& f, const std::string& key) {
      if (!f.empty() && !fs::is_regular_file(f))
        fail_input(config_.source.string(), ": ", key, ": ", f.string(), " does not exist (or is not a file)");
    };
    check(config_.lidar, "lidar");
    check(config_.dem, "dem");
    for (std::size_t i = 0; i < config_.images.size(); ++i) {
      check(config_.images[i].image, "images[" + std::to_string(i) + "].image");
      check(config_.images[i].imd, "images[" + std::to_string(i) + "].imd");
    }
    for (std::size_t i = 0; i < config_.scenes.size(); ++i) {
      check(config_.scenes[i].image, "scenes[" + std::to_string(i) + "].image");
      check(config_.scenes[i].imd, "scenes[" + std::to_string(i) + "].imd");
    }
    if (config_.aoi_lonlat.empty()) check(config_.aoi_kml, "aoi_kml");
  }

  int index_of(const std::string& stage) const {
    const auto& s = pipeline_stages();
    return int(std::find(s.begin(), s.end(), stage) - s.begin());
  }
  bool enabled(const std::string& stage) const { return index_of(stage) <= to_; }

  void log(json j) {
    j["time"] = utc_timestamp();
    log_ << j.dump() << "\n" << std::flush;
  }
  void emit(const PipelineEvent& e) {
    if (options_.on_event) options_.on_event(e);
  }

  fs::path manifest_path(const std::string& stage, const std::string& item) const {
    return out_ / "manifests" / (item.empty() ? stage + ".json" : stage + "@" + item + ".json");
  }

  StreamOptions stream(const std::string& stage, const std::string& item, int index, int count) {
    StreamOptions so = options_.stream;
    so.progress = [this, stage, item, index, count](i64 done, i64 total) {
      PipelineEvent e;
      e.kind = PipelineEvent::Kind::Progress;
      e.stage = stage, e.item = item, e.index = index, e.count = count;
      e.tiles_done = done, e.tiles_total = total;
      emit(e);
    };
    return so;
  }

  std::vector<FileRecord> records(const std::vector<fs::path>& files) {
    std::vector<FileRecord> r;
    for (const fs::path& f : files) r.push_back(digests_.record(f));
    return r;
  }

  // The manifest of an up-to-date stage, or none.
  std::optional<StageManifest> up_to_date(const StageCall& call) {
    const fs::path path = manifest_path(call.stage, call.item);
    if (!fs::exists(path)) return std::nullopt;
    std::optional<StageManifest> m;
    try {
      std::ifstream in(path);
      m = StageManifest::from_json(json::parse(in));
    } catch (const json::exception&) {
      return std::nullopt;
    }
    if (!m || m->tool_version != options_.tool_version || m->options != call.options) return std::nullopt;
    std::vector<FileRecord> now;
    for (const fs::path& f : call.inputs) {
      if (!fs::exists(f)) return std::nullopt;
      now.push_back(digests_.record(f));
    }
    if (now != m->inputs) return std::nullopt;
    for (const FileRecord& r : m->outputs) {
      const fs::path f = digests_.resolve(r.path);
      if (!fs::exists(f) || !(digests_.record(f) == r)) return std::nullopt;
    }
    return m;
  }

  // Runs a stage unless it is up to date; returns its manifest.
  StageManifest run_stage(StageCall call) {
    PipelineEvent e;
    e.stage = call.stage, e.item = call.item, e.index = call.index, e.count = call.count;
    const bool forced = index_of(call.stage) >= from_;
    if (!require_.empty()) {
      // A job's prerequisite: checked, never run.
      if (auto m = up_to_date(call)) return *m;
      fail_input(require_, " (stage ", label(call), " is not)");
    }
    if (auto m = up_to_date(call)) {
      if (!forced) {
        ++summary_.skipped;
        e.kind = PipelineEvent::Kind::Skip;
        e.seconds = m->seconds;
        emit(e);
        log({{"event", "skip"}, {"stage", call.stage}, {"item", call.item}});
        return *m;
      }
    } else if (!options_.from.empty() && !forced) {
      fail_input("run: stage ", label(call), " is not up to date, and --from ", options_.from,
                 " comes after it: run from it (--from ", call.stage, ") or from an earlier stage");
    }
    const fs::path manifest = manifest_path(call.stage, call.item);
    std::error_code ec;
    fs::remove(manifest, ec);
    for (const fs::path& p : call.owned) fs::remove_all(p, ec);
    e.kind = PipelineEvent::Kind::Start;
    emit(e);
    log({{"event", "start"}, {"stage", call.stage}, {"item", call.item}});
    for (const fs::path& f : call.inputs)
      if (!fs::exists(f)) fail_input(label(call), ": input ", f.string(), " does not exist");

    const Stopwatch watch;
    StageManifest m;
    m.stage = call.item.empty() ? call.stage : call.stage + "@" + call.item;
    m.tool_version = options_.tool_version;
    m.options = call.options;
    m.inputs = records(call.inputs);
    try {
      m.summary = call.body();
    } catch (const InputError& err) {
      fail_input(label(call), ": ", err.message());
    } catch (const fs::filesystem_error& err) {
      fail_input(label(call), ": ", err.what());
    }
    // What the stage freed (OpenCV's, GDAL's, ours) goes back to the system
    // before the next one runs.
    release_freed_memory();
    m.seconds = watch.seconds();
    m.peak_rss_mib = peak_rss_mib();
    std::vector<fs::path> outputs;
    for (const fs::path& p : call.owned) {
      if (fs::is_directory(p))
        for (const fs::path& f : pipeline_detail::files_under(p)) outputs.push_back(f);
      else if (fs::exists(p))
        outputs.push_back(p);
    }
    m.outputs = records(outputs);
    write_file_atomically(manifest, m.to_json().dump(2) + "\n");
    ++summary_.ran;
    e.kind = PipelineEvent::Kind::Done;
    e.seconds = m.seconds;
    emit(e);
    log({{"event", "done"}, {"stage", call.stage}, {"item", call.item}, {"seconds", m.seconds},
         {"peak_rss_mib", m.peak_rss_mib}});
    return m;
  }

  static std::string label(const StageCall& c) { return c.item.empty() ? c.stage : c.stage + " " + c.item; }

  json heights_options() const {
    json j;
    if (config_.height_range_m) j["height_range_m"] = {(*config_.height_range_m)[0], (*config_.height_range_m)[1]};
    if (!config_.dem.empty()) j["dem"] = config_.dem.string();
    return j;
  }
  std::pair<double, double> height_range() {
    if (config_.height_range_m) return {(*config_.height_range_m)[0], (*config_.height_range_m)[1]};
    if (!dem_range_) dem_range_ = dem_height_range(config_.dem, options_.stream);
    return *dem_range_;
  }
  std::vector<fs::path> dem_inputs() const {
    return config_.dem.empty() ? std::vector<fs::path>{} : std::vector<fs::path>{config_.dem};
  }

  // ---- the stages --------------------------------------------------------

  // The chips stage: every scene cut to the AOI polygon (chips.hpp).
  fs::path chips_dir() const { return out_ / "chips"; }
  void stage_chips() {
    StageCall c;
    c.stage = "chips";
    c.options = {{"chips", config_.stage_options("chips")}, {"heights", heights_options()},
                 {"aoi_lonlat", config_.aoi_lonlat}, {"aoi_kml", config_.aoi_kml.string()}};
    c.options["scenes"] = json::array();
    for (const AoiImage& scene : config_.scenes) {
      c.options["scenes"].push_back({{"id", scene.id}, {"image", scene.image.string()}, {"imd", scene.imd.string()}});
      c.inputs.push_back(scene.image);
      if (!scene.imd.empty()) c.inputs.push_back(scene.imd);
    }
    if (config_.aoi_lonlat.empty()) c.inputs.push_back(config_.aoi_kml);
    for (const fs::path& d : dem_inputs()) c.inputs.push_back(d);
    c.owned = {chips_dir()};
    c.body = [this] {
      ChipOptions o;
      std::tie(o.height_min, o.height_max) = height_range();
      o.margin_px = config_.chips.margin_px;
      o.partial = parse_partial_cover(config_.chips.partial);
      o.stream = stream("chips", "", 0, 1);
      const auto polygon = config_.aoi_lonlat.empty() ? raster::read_aoi_polygon(config_.aoi_kml) : config_.aoi_lonlat;
      const std::vector<ChipResult> chips = cut_chips(config_.scenes, polygon, chips_dir(), o);
      json skipped = json::object();
      for (const ChipResult& r : chips)
        if (!r.skipped.empty()) skipped[r.id] = r.skipped;
      const std::size_t cut = chips.size() - skipped.size();
      if (cut < 2)
        fail_input("only ", cut, " of the ", chips.size(), " scenes cover the AOI (", (chips_dir() / "chips.json").string(),
                   " says why each was skipped): a stereo pair needs two");
      return json{{"chips", cut}, {"skipped", skipped}};
    };
    run_stage(std::move(c));
  }
  // The chips the chips stage cut: the images of every later stage.
  std::vector<AoiImage> read_chips() const {
    const fs::path path = chips_dir() / "chips.json";
    if (!fs::exists(path)) fail_input(path.string(), " does not exist: run the chips stage (without --from)");
    const json j = read_json_file(path, " (the chips stage writes it)");
    std::vector<AoiImage> images;
    for (const json& r : j.at("chips")) {
      if (r.contains("skipped")) continue;
      AoiImage image;
      image.id = r.at("id").get<std::string>();
      image.image = r.at("chip").get<std::string>();
      const fs::path imd = chips_dir() / (image.id + ".IMD");
      if (fs::exists(imd)) image.imd = imd;
      images.push_back(image);
    }
    return images;
  }

  // The toa stage: an image's top-of-atmosphere reflectance (toa.hpp).
  fs::path toa_path(const AoiImage& image) const { return out_ / "toa" / (image.id + ".tif"); }
  void stage_toa(const AoiImage& image, int index, int count) {
    StageCall c;
    c.stage = "toa", c.item = image.id, c.index = index, c.count = count;
    c.options = {{"image", image.image.string()}, {"imd", image.imd.string()}};
    if (image.imd.empty())
      fail_input("toa ", image.id, ": ", image.image.string(),
                 " has no .IMD (its calibration): give one, or set toa.enabled to false");
    c.inputs = {image.image, image.imd};
    c.owned = {toa_path(image)};
    c.body = [this, image, index, count] {
      fs::create_directories(toa_path(image).parent_path());
      const ToaImageResult r = write_toa_image(image.image, image.imd, toa_path(image), stream("toa", image.id, index, count));
      return json{{"bands", r.to_json()}};
    };
    run_stage(std::move(c));
  }

  fs::path keypoints_path(const AoiImage& image) const { return out_ / "keypoints" / (image.id + ".kp"); }

  // Every image's keypoints, once for all the pairs it is in.
  void stage_keypoints(const AoiImage& image, int index, int count) {
    StageCall c;
    c.stage = "keypoints", c.item = image.id, c.index = index, c.count = count;
    c.options = {{"keypoints", config_.stage_options("keypoints")}, {"image", image.image.string()}};
    c.inputs = {image.image};
    c.owned = {keypoints_path(image)};
    c.body = [this, image, index, count] {
      fs::create_directories(keypoints_path(image).parent_path());
      const geometry::KeypointGrid g = geometry::detect_keypoint_grid(
          *raster::GdalSource::open(image.image), config_.keypoints, stream("keypoints", image.id, index, count));
      write_keypoint_grid(g, keypoints_path(image));
      return json{{"windows", g.windows.size()}, {"keypoints", g.set.keypoints.size()}, {"window_px", g.options.window}};
    };
    run_stage(std::move(c));
  }
  // An image's keypoint file, which must exist (the keypoints stage writes it).
  fs::path keypoints_of(const AoiImage& image) const {
    const fs::path f = keypoints_path(image);
    if (!fs::exists(f)) fail_input(f.string(), " does not exist: run the keypoints stage (without --from)");
    return f;
  }

  fs::path adjust_json() const { return out_ / "adjust" / "rpcs.json"; }
  // The files the corrected RPCs come from (none when the adjustment is off).
  std::vector<fs::path> rpc_inputs() const {
    return config_.adjust.enabled ? std::vector<fs::path>{adjust_json()} : std::vector<fs::path>{};
  }
  // An image's RPC as the stages after the adjustment use it.
  geometry::RpcModel rpc_of(const AoiImage& image) {
    if (!config_.adjust.enabled) return geometry::read_rpc(image.image);
    if (!adjusted_) {
      if (!fs::exists(adjust_json()))
        fail_input(adjust_json().string(), " does not exist: run the adjust stage (without --from)");
      adjusted_ = read_adjusted_rpcs(adjust_json());
    }
    const auto it = adjusted_->find(image.id);
    if (it == adjusted_->end()) fail_input(adjust_json().string(), ": no corrected RPC for image '", image.id, "'");
    return it->second;
  }

  void stage_adjust() {
    StageCall c;
    c.stage = "adjust";
    c.options = {{"adjust", config_.stage_options("adjust")}, {"heights", heights_options()}};
    c.options["images"] = json::array();
    for (const AoiImage& image : images_) {
      c.options["images"].push_back({{"id", image.id}, {"image", image.image.string()}});
      c.inputs.push_back(image.image);
      c.inputs.push_back(keypoints_path(image));
    }
    for (const fs::path& d : dem_inputs()) c.inputs.push_back(d);
    c.owned = {out_ / "adjust"};
    c.body = [this] {
      BundleAdjustOptions o;
      std::tie(o.height_min, o.height_max) = height_range();
      o.keypoints = config_.keypoints;
      o.gauge = geometry::parse_bias_gauge(config_.adjust.gauge);
      o.outlier_px = config_.adjust.outlier_px;
      o.prior_threshold_px = config_.adjust.prior_threshold_px;
      o.threads = options_.stream.resolved_threads();
      o.memory_budget = options_.stream.memory_budget;
      std::vector<AdjustImage> images;
      for (const AoiImage& image : images_) {
        if (image.id == config_.adjust.reference) o.reference = int(images.size());
        images.push_back({image.id, image.image, geometry::read_rpc(image.image), keypoints_of(image)});
      }
      const BundleAdjustResult r = bundle_adjust(images, o);
      write_adjustment(out_ / "adjust", images, o, r);
      adjusted_.reset();
      json biases = json::object();
      for (const ImageAdjustment& i : r.images) biases[i.id] = {{"dx", i.dx}, {"dy", i.dy}};
      return json{{"tracks", r.tracks},
                  {"observations", r.observations},
                  {"residual_rms_px", {{"before", r.before.rms_px}, {"after", r.after.rms_px}}},
                  {"residual_median_px", {{"before", r.before.median_px}, {"after", r.after.median_px}}},
                  {"biases_px", biases},
                  {"gauge", r.gauge}};
    };
    run_stage(std::move(c));
  }

  void stage_pairs() {
    StageCall c;
    c.stage = "pairs";
    c.options = {{"pairs", config_.stage_options("pairs")}, {"heights", heights_options()},
                 {"aoi_lonlat", config_.aoi_lonlat}};
    c.options["images"] = json::array();
    for (const AoiImage& image : images_) {
      c.options["images"].push_back({{"id", image.id}, {"image", image.image.string()}, {"imd", image.imd.string()}});
      c.inputs.push_back(image.image);
      if (!image.imd.empty()) c.inputs.push_back(image.imd);
    }
    for (const fs::path& d : dem_inputs()) c.inputs.push_back(d);
    for (const fs::path& f : rpc_inputs()) c.inputs.push_back(f);
    c.owned = {out_ / "pairs.json"};
    c.body = [this] {
      const auto [h_min, h_max] = height_range();
      std::optional<GroundPoint> centre;
      if (!config_.aoi_lonlat.empty()) {
        GroundPoint g{0, 0, 0.5 * (h_min + h_max)};
        for (const auto& p : config_.aoi_lonlat) g.lon += p[0], g.lat += p[1];
        g.lon /= double(config_.aoi_lonlat.size());
        g.lat /= double(config_.aoi_lonlat.size());
        centre = g;
      }
      std::vector<geometry::RpcModel> rpcs;
      for (const AoiImage& image : images_) rpcs.push_back(rpc_of(image));
      const PairSelection s = select_image_pairs(images_, centre, h_min, h_max, config_.pairs.selection, rpcs);
      json j = s.to_json(config_.pairs.selection);
      if (config_.pairs.max_pairs > 0 && int(j["pairs"].size()) > config_.pairs.max_pairs) {
        json kept = json::array();
        for (int i = 0; i < config_.pairs.max_pairs; ++i) kept.push_back(j["pairs"][std::size_t(i)]);
        for (std::size_t i = std::size_t(config_.pairs.max_pairs); i < j["pairs"].size(); ++i) {
          json r = j["pairs"][i];
          r["rejected"] = "beyond max_pairs = " + std::to_string(config_.pairs.max_pairs);
          j["rejected_pairs"].push_back(r);
        }
        j["pairs"] = kept;
      }
      if (j["pairs"].empty()) fail_input("no pair passes the selection (pairs.json lists why each was rejected)");
      write_file_atomically(out_ / "pairs.json", j.dump(2) + "\n");
      return json{{"selected", j["pairs"].size()}, {"rejected", j["rejected_pairs"].size()},
                  {"dropped_images", j["dropped_images"].size()}};
    };
    run_stage(std::move(c));
  }

  std::vector<PairJob> read_pairs() {
    const fs::path path = out_ / "pairs.json";
    if (!fs::exists(path)) fail_input(path.string(), " does not exist: run the pairs stage (without --from)");
    const json j = read_json_file(path, " (the pairs stage writes it)");
    std::map<std::string, const AoiImage*> by_id;
    for (const AoiImage& image : images_) by_id[image.id] = &image;
    std::vector<PairJob> pairs;
    for (const json& p : j.at("pairs")) {
      PairJob job;
      job.id = p.at("id").get<std::string>();
      const auto ref = by_id.find(p.at("reference").get<std::string>());
      const auto sec = by_id.find(p.at("secondary").get<std::string>());
      if (ref == by_id.end() || sec == by_id.end())
        fail_input(path.string(), ": pair ", job.id, " names an image the configuration does not have");
      job.reference = ref->second;
      job.secondary = sec->second;
      job.dir = out_ / "pairs" / job.id;
      job.expected_span_px = p.value("expected_disparity_span_px", 0.0);
      pairs.push_back(job);
    }
    return pairs;
  }

  // What rectify wrote for the pair: what the later per-pair stages read.
  static std::vector<fs::path> rect_files(const PairJob& p) { return rectify_outputs(p.dir / "rect"); }

  void stage_rectify(const PairJob& p, int index, int count) {
    StageCall c;
    c.stage = "rectify", c.item = p.id, c.index = index, c.count = count;
    c.options = {{"rectify", config_.stage_options("rectify")}, {"heights", heights_options()},
                 {"reference", p.reference->image.string()}, {"secondary", p.secondary->image.string()}};
    c.inputs = {p.reference->image, p.secondary->image, keypoints_path(*p.reference), keypoints_path(*p.secondary)};
    for (const fs::path& d : dem_inputs()) c.inputs.push_back(d);
    for (const fs::path& f : rpc_inputs()) c.inputs.push_back(f);
    c.owned = {p.dir / "rect"};
    c.body = [this, p, index, count] {
      RectifyOptions o;
      o.tile = config_.rectify.tile;
      o.overlap = config_.rectify.overlap;
      o.min_matches = config_.rectify.min_matches;
      o.interpolation = raster::parse_interpolation(config_.rectify.interpolation);
      std::tie(o.height_min, o.height_max) = height_range();
      if (!config_.dem.empty()) {
        o.dem = config_.dem;
        o.dem_margin_m = config_.rectify.dem_margin_m;
        o.height_min -= o.dem_margin_m;
        o.height_max += o.dem_margin_m;
      }
      o.stream = stream("rectify", p.id, index, count);
      auto ref_pixels = raster::GdalSource::open(p.reference->image);
      auto sec_pixels = raster::GdalSource::open(p.secondary->image);
      // Both images' keypoints are held through the rectification: what
      // they take is not the stream's.
      const geometry::KeypointGrid ref_keypoints = geometry::read_keypoint_grid(keypoints_of(*p.reference));
      const geometry::KeypointGrid sec_keypoints = geometry::read_keypoint_grid(keypoints_of(*p.secondary));
      ref_keypoints.check_image(ref_pixels->info(), keypoints_path(*p.reference).string(), p.reference->image.string());
      sec_keypoints.check_image(sec_pixels->info(), keypoints_path(*p.secondary).string(), p.secondary->image.string());
      const std::int64_t held = ref_keypoints.bytes() + sec_keypoints.bytes();
      if (held > o.stream.memory_budget / 2)
        fail_input("rectify ", p.id, ": the two images' keypoints take ", held >> 20, " MiB, more than half of --memory (",
                   o.stream.memory_budget >> 20, " MiB): give more memory or fewer keypoints.max_keypoints");
      o.stream.memory_budget -= held;
      const StereoImage ref{ref_pixels.get(), rpc_of(*p.reference), p.reference->image.string(), &ref_keypoints};
      const StereoImage sec{sec_pixels.get(), rpc_of(*p.secondary), p.secondary->image.string(), &sec_keypoints};
      const RectifySummary s = rectify_pair(ref, sec, o, p.dir / "rect");
      const RectificationEvaluation& ev = s.evaluation;
      return json{{"width", s.plan.width},
                  {"height", s.plan.height},
                  {"disparity_range", {s.plan.disparity_min, s.plan.disparity_max}},
                  {"rectification_error_px",
                   {{"points", ev.points}, {"mean", ev.mean_dy}, {"median", ev.median_dy}, {"max", ev.max_dy}}}};
    };
    run_stage(std::move(c));
  }

  void stage_match(const PairJob& p, int index, int count) {
    StageCall c;
    c.stage = "match", c.item = p.id, c.index = index, c.count = count;
    c.options = {{"match", config_.stage_options("match")}};
    c.inputs = {p.dir / "rect" / "ref_rect.tif", p.dir / "rect" / "sec_rect.tif", p.dir / "rect" / "tiles.json"};
    c.owned = {p.dir / "disparity.tif", p.dir / "disparity.png", p.dir / "disparity.png.json"};
    c.body = [this, p, index, count] {
      MatcherOptions o;
      o.algo = parse_matcher_algo(config_.match.algo);
      o.range_margin = config_.match.range_margin;
      for (SgmOptions* so : {&o.sgm, &o.mgm}) {  // the one in use by algo
        so->paths = config_.match.paths;
        so->cost = parse_sgm_cost(config_.match.cost);
        so->lr_max_diff = config_.match.lr_check;
      }
      o.opencv.lr_max_diff = config_.match.lr_check < 0 ? -1 : int(std::lround(config_.match.lr_check));
      StreamOptions so = stream("match", p.id, index, count);
      so.tile_width = so.tile_height = config_.match.tile;
      const auto left = raster::open_raster(p.dir / "rect" / "ref_rect.tif");
      const auto right = raster::open_raster(p.dir / "rect" / "sec_rect.tif");
      PlanRangeOptions pro;
      pro.source = parse_range_source(config_.match.range_source);
      const CoarseRangeSummary coarse = plan_match_ranges(o, p.dir / "rect" / "tiles.json", pro, CoarseRangeOptions{},
                                                          *left, *right, so, p.dir / "disparity.tif");
      const MatchSummary s = write_disparity(*left, *right, {p.dir / "disparity.tif", {}, p.dir / "disparity.png"}, o, so);
      json figures = {{"valid", s.valid},
                      {"density", s.width * s.height > 0 ? double(s.valid) / double(s.width * s.height) : 0.0},
                      {"disparities_widest_tile", s.disparities},
                      {"disparities_mean_tile", s.ranges.mean},
                      {"mde_per_s", s.mde_per_s()},
                      {"range_source", range_source_name(pro.source)}};
      if (coarse.cells > 0)
        figures["coarse_ranges"] = {{"factor", coarse.factor},
                                    {"cells", coarse.cells},
                                    {"measured", coarse.measured},
                                    {"fallback", coarse.fallback},
                                    {"no_image", coarse.no_image},
                                    {"mean_cell_width", coarse.mean_cell_width},
                                    {"seconds", coarse.seconds}};
      return figures;
    };
    run_stage(std::move(c));
  }

  void stage_dsm(const PairJob& p, int index, int count) {
    StageCall c;
    c.stage = "dsm", c.item = p.id, c.index = index, c.count = count;
    c.options = {{"dsm", config_.stage_options("dsm")}};
    c.inputs = rect_files(p);
    c.inputs.push_back(p.dir / "disparity.tif");
    c.owned = {p.dir / "dsm.tif", p.dir / "dsm.json"};
    c.body = [this, p, index, count] {
      PairwiseDsmOptions o;
      o.stream = stream("dsm", p.id, index, count);
      o.gsd_m = config_.dsm.gsd_m;
      o.statistic = parse_cell_statistic(config_.dsm.statistic);
      o.max_residual_px = config_.dsm.max_residual_px;
      o.height_margin_m = config_.dsm.height_margin_m;
      const RectifiedPair pair = read_rectified_pair(p.dir / "rect");
      const PairwiseDsmSummary s = write_pairwise_dsm(pair, p.dir / "disparity.tif", p.dir / "dsm.tif", {}, o);
      const json j = s.to_json();
      json out = json::object();
      for (const char* key : {"points", "cells", "grid"})
        if (j.contains(key)) out[key] = j[key];
      return out;
    };
    run_stage(std::move(c));
  }

  void stage_fuse(const std::vector<PairJob>& pairs) {
    StageCall c;
    c.stage = "fuse";
    c.options = {{"fuse", config_.stage_options("fuse")}};
    for (const PairJob& p : pairs) c.inputs.push_back(p.dir / "dsm.tif");
    c.owned = {out_ / "fused"};
    c.body = [this, inputs = c.inputs] {
      FuseOptions o;
      o.stream = stream("fuse", "", 0, 1);
      o.min_count = config_.fuse.min_count;
      const fs::path dir = out_ / "fused";
      const FuseSummary s = write_fused_dsm(inputs, dir / "dsm.tif", dir / "counts.tif", dir / "nmad.tif", o);
      const auto fused = raster::GdalSource::open(dir / "dsm.tif");
      write_hillshade_png(*fused, s.grid.dx, s.grid.dy, dir / "hillshade.png", o.stream);
      return json{{"inputs", inputs.size()}, {"grid", {{"width", s.grid.width}, {"height", s.grid.height}}}};
    };
    run_stage(std::move(c));
  }

  void stage_align() {
    StageCall c;
    c.stage = "align";
    c.options = {{"align", config_.stage_options("align")}};
    c.inputs = {config_.lidar, out_ / "fused" / "dsm.tif"};
    c.owned = {out_ / "aligned"};
    c.body = [this] {
      AlignOptions o;
      o.max_shift_m = config_.align.max_shift_m;
      o.clip_m = config_.align.clip_m;
      o.cells = parse_align_cells(config_.align.cells);
      o.buildings.min_height_m = config_.align.min_height_m;
      o.buildings.max_building_m = config_.align.max_building_m;
      o.stream = stream("align", "", 0, 1);
      const AlignSummary s = write_aligned_lidar(config_.lidar, out_ / "fused" / "dsm.tif", out_ / "aligned" / "lidar.tif", o);
      return s.to_json();
    };
    run_stage(std::move(c));
  }

  void stage_truth(const PairJob& p, int index, int count) {
    StageCall c;
    c.stage = "truth", c.item = p.id, c.index = index, c.count = count;
    c.options = {{"ground_truth", config_.stage_options("ground_truth")}, {"masks", config_.stage_options("masks")}};
    c.inputs = rect_files(p);
    c.inputs.push_back(out_ / "aligned" / "lidar.tif");
    const auto exact = exact_truth_files(p);
    if (exact) c.inputs.insert(c.inputs.end(), exact->begin(), exact->end());
    c.owned = {p.dir / "truth"};
    c.body = [this, p, index, count] {
      const RectifiedPair pair = read_rectified_pair(p.dir / "rect");
      const fs::path lidar = out_ / "aligned" / "lidar.tif";
      GroundTruthOptions o;
      o.lrrl_threshold_px = config_.ground_truth.lrrl_threshold_px;
      o.gaps.max_gap_cells = config_.ground_truth.max_gap_cells;
      o.stream = stream("truth", p.id, index, count);
      MaskOptions mo;
      mo.buildings.min_height_m = config_.masks.min_height_m;
      mo.buildings.max_building_m = config_.masks.max_building_m;
      mo.gaps = o.gaps;
      mo.height_margin_m = o.height_margin_m;
      mo.stream = o.stream;
      const auto [t, m] = write_truth_and_masks(pair, lidar, p.dir / "truth", o, mo);
      const json tj = t.to_json();
      json figures = {{"reference", tj.contains("reference") ? tj["reference"] : json(nullptr)},
                      {"ref_building_fraction", m.ref_pixels > 0 ? double(m.ref_buildings) / double(m.ref_pixels) : 0.0},
                      {"exact_truth", nullptr}};
      if (const auto files = exact_truth_files(p)) {
        // A synthetic AOI: the truth against the renderer's exact correspondences.
        const SyntheticTruth truth = read_synthetic_truth((*files)[0]);
        ExactTruthOptions eo;
        eo.labels = (*files)[3];
        const ExactTruthComparison e = compare_with_exact_truth(
            pair, p.dir / "truth" / "disp_ref.tif", (*files)[1], (*files)[2], truth.true_rpc(p.secondary->id),
            truth.utm_epsg, eo);
        write_file_atomically(p.dir / "truth" / "exact_truth.json", e.to_json().dump(2) + "\n");
        figures["exact_truth"] = e.to_json();
        figures["exact_truth"].erase("definition");
      }
      return figures;
    };
    run_stage(std::move(c));
  }

  // A synthetic AOI's exact truth for a pair: truth.json, both images'
  // points rasters and the labels, all beside the configuration's truth.json.
  std::optional<std::array<fs::path, 4>> exact_truth_files(const PairJob& p) const {
    if (config_.truth.empty()) return std::nullopt;
    const fs::path dir = config_.truth.parent_path();
    std::array<fs::path, 4> f = {config_.truth, dir / ("points_" + p.reference->id + ".tif"),
                                 dir / ("points_" + p.secondary->id + ".tif"), dir / "labels.tif"};
    for (const fs::path& x : f)
      if (!fs::exists(x)) return std::nullopt;
    return f;
  }

  void stage_export(const std::vector<PairJob>& pairs) {
    StageCall c;
    c.stage = "export";
    c.options = {{"export", config_.stage_options("export")}, {"float_pixels", config_.toa.enabled}};
    std::vector<DatasetPair> dataset;
    for (const PairJob& p : pairs) {
      for (const fs::path& f : rect_files(p)) c.inputs.push_back(f);
      for (const fs::path& f : pipeline_detail::files_under(p.dir / "truth")) c.inputs.push_back(f);
      dataset.push_back({p.dir / "rect", p.dir / "truth"});
    }
    c.owned = {out_ / "dataset"};
    c.body = [this, dataset] {
      DatasetOptions o;
      o.kitti_png = config_.export_.kitti;
      o.float_pixels = config_.toa.enabled;
      const DatasetSummary s = export_dataset(dataset, out_ / "dataset", o);
      return json{{"pairs", s.pair_ids}};
    };
    run_stage(std::move(c));
  }

  fs::path score_path(const PairJob& p) const { return out_ / "scores" / (p.id + ".json"); }
  DatasetEvalOptions eval_options(StreamOptions stream) const {
    DatasetEvalOptions o;
    o.matchers = config_.eval.matchers;
    o.stream = std::move(stream);
    return o;
  }

  // One pair of the dataset scored: the matchers run on its chips, against its truth.
  void stage_score(const PairJob& p, int index, int count) {
    StageCall c;
    c.stage = "score", c.item = p.id, c.index = index, c.count = count;
    c.options = {{"eval", config_.stage_options("eval")}};
    c.inputs = {out_ / "dataset" / "pairs.json"};
    for (const fs::path& f : pipeline_detail::files_under(out_ / "dataset" / p.id)) c.inputs.push_back(f);
    c.owned = {score_path(p)};
    c.body = [this, p, index, count] {
      const PairEvaluation e = evaluate_dataset_pair(out_ / "dataset", p.id, out_ / "scores",
                                                     eval_options(stream("score", p.id, index, count)));
      write_file_atomically(score_path(p), e.to_json().dump(2) + "\n");
      json bad1 = json::object();
      for (const json& row : e.rows) bad1[row["matcher"].get<std::string>()] = row["all"]["bad1"];
      return json{{"bad1", bad1}};
    };
    run_stage(std::move(c));
  }

  // The pairs' scores pooled: eval.json, eval.csv, figure10.svg.
  void stage_eval(const std::vector<PairJob>& pairs) {
    StageCall c;
    c.stage = "eval";
    c.options = {{"eval", config_.stage_options("eval")}};
    c.inputs = {out_ / "dataset" / "pairs.json"};
    for (const PairJob& p : pairs) c.inputs.push_back(score_path(p));
    c.owned = {out_ / "eval"};
    c.body = [this, pairs] {
      std::vector<PairEvaluation> scored;
      for (const PairJob& p : pairs) scored.push_back(read_pair_evaluation(score_path(p)));
      const DatasetEvalSummary s =
          pool_dataset_evaluation(out_ / "dataset", scored, out_ / "eval", eval_options(stream("eval", "", 0, 1)));
      json j = json::object();
      if (s.report.contains("by_time_difference")) j["by_time_difference"] = s.report["by_time_difference"];
      return j;
    };
    run_stage(std::move(c));
  }

  // summary.json from the manifests (every stage's figures, time, memory).
  void stage_report(const std::vector<PairJob>& pairs) {
    StageCall c;
    c.stage = "report";
    c.options = json::object();
    std::vector<fs::path> manifests;
    for (const std::string& stage : pipeline_stages()) {
      if (stage == "report" || (stage == "adjust" && !config_.adjust.enabled) ||
          (stage == "chips" && config_.scenes.empty()) || (stage == "toa" && !config_.toa.enabled))
        continue;
      const bool per_pair = stage == "rectify" || stage == "match" || stage == "dsm" || stage == "truth" || stage == "score";
      if (stage == "toa" || stage == "keypoints")
        for (const AoiImage& image : images_) manifests.push_back(manifest_path(stage, image.id));
      else if (per_pair)
        for (const PairJob& p : pairs) manifests.push_back(manifest_path(stage, p.id));
      else
        manifests.push_back(manifest_path(stage, ""));
    }
    c.inputs = manifests;
    for (const fs::path& f : {out_ / "pairs.json", out_ / "eval" / "eval.json"}) c.inputs.push_back(f);
    c.owned = {out_ / "summary.json", out_ / "report"};
    c.body = [this, manifests, pairs] {
      json stages = json::object();
      json per_pair = json::object();
      double total = 0, peak = 0;
      for (const fs::path& path : manifests) {
        std::ifstream in(path);
        const auto m = StageManifest::from_json(json::parse(in));
        if (!m) fail_input(path.string(), ": not a stage manifest");
        const auto at = m->stage.find('@');
        const std::string stage = m->stage.substr(0, at);
        json& s = stages[stage];
        if (s.is_null()) s = {{"seconds", 0.0}, {"peak_rss_mib", 0.0}, {"items", 0}};
        s["seconds"] = s["seconds"].get<double>() + m->seconds;
        s["peak_rss_mib"] = std::max(s["peak_rss_mib"].get<double>(), m->peak_rss_mib);
        s["items"] = s["items"].get<int>() + 1;
        total += m->seconds;
        peak = std::max(peak, m->peak_rss_mib);
        if (at == std::string::npos)
          s["summary"] = m->summary;
        else if (stage == "toa" || stage == "keypoints")
          s["per_image"][m->stage.substr(at + 1)] = m->summary;
        else
          per_pair[m->stage.substr(at + 1)][stage] = m->summary;
      }
      const json selection = read_json_file(out_ / "pairs.json", "");
      const json eval = read_json_file(out_ / "eval" / "eval.json", "");
      json report = {{"name", config_.name},
                     {"config", config_.source.string()},
                     {"pairs", selection["pairs"]},
                     {"rejected_pairs", selection["rejected_pairs"].size()},
                     {"images", selection["images"]},
                     {"centre", selection["centre"]},
                     {"aoi_lonlat", config_.aoi_lonlat},
                     {"stages", stages},
                     {"per_pair", per_pair},
                     {"evaluation", eval},
                     {"stage_seconds_total", total},
                     {"peak_rss_mib", peak},
                     {"memory_budget_mib", double(options_.stream.memory_budget) / double(1 << 20)}};
      write_file_atomically(out_ / "summary.json", report.dump(2) + "\n");
      std::vector<std::string> ids;
      for (const PairJob& p : pairs) ids.push_back(p.id);
      pipeline_detail::write_html_report(out_, ids, report);
      summary_.report = report;
      return json{{"stages", stages.size()}};
    };
    run_stage(std::move(c));
    // Skipped: the report of the run that wrote it.
    if (summary_.report.is_null()) summary_.report = read_json_file(out_ / "summary.json", "");
  }

  const PipelineConfig& config_;
  const PipelineOptions& options_;
  fs::path out_;
  DigestCache digests_;
  int from_ = 0, to_ = 0;  // the first stage forced to run (past the last: none), the last stage run
  int groups_ = 0;        // item groups shared out so far (for_claimed)
  std::string require_;   // set: stages are prerequisites of a job, checked only (this says what to run)
  std::optional<std::pair<double, double>> dem_range_;
  std::vector<AoiImage> images_;  // the images of the stages from adjust on: the configuration's, the chips, or their reflectance
  std::optional<std::map<std::string, geometry::RpcModel>> adjusted_;  // rpcs.json, once read
  std::ofstream log_;
  PipelineSummary summary_;
};

}  // namespace

json PipelineJob::to_json() const {
  return {{"job", job}, {"pair", pair}, {"stages", stages}, {"after", after}, {"cost", cost}};
}

PipelineSummary run_pipeline(const PipelineConfig& config, const PipelineOptions& options) {
  if (options.out_dir.empty()) fail_input("run: the output folder must not be empty");
  if (options.share.ranks < 1 || options.share.rank < 0 || options.share.rank >= options.share.ranks)
    fail_input("run: rank ", options.share.rank, " of ", options.share.ranks, " processes");
  if (options.job >= 0) {
    if (options.share.ranks > 1) fail_input("run: --job runs one job in one process, not under ", options.share.ranks, " ranks");
    PipelineOptions o = options;
    o.from.clear(), o.to.clear();
    return Runner(config, o).run_job(options.job);
  }
  return Runner(config, options).run();
}

std::vector<PipelineJob> plan_pipeline(const PipelineConfig& config, const PipelineOptions& options) {
  if (options.out_dir.empty()) fail_input("plan: the output folder must not be empty");
  PipelineOptions o = options;
  o.from.clear(), o.to = "pairs", o.job = -1, o.share = {};
  Runner runner(config, o);
  runner.run();
  const std::vector<PipelineJob> jobs = runner.jobs();
  std::string lines;
  for (const PipelineJob& j : jobs) lines += j.to_json().dump() + "\n";
  write_file_atomically(jobs_path(fs::absolute(options.out_dir)), lines);
  return jobs;
}

std::vector<PipelineJob> read_pipeline_jobs(const fs::path& out_dir) {
  const fs::path path = jobs_path(out_dir);
  std::ifstream in(path);
  if (!in) fail_input(path.string(), " does not exist: run `tessera plan CONFIG --out ", out_dir.string(), "` first");
  std::vector<PipelineJob> jobs;
  std::string line;
  for (int n = 1; std::getline(in, line); ++n) {
    try {
      const json j = json::parse(line);
      PipelineJob job;
      job.job = j.at("job").get<int>();
      job.pair = j.at("pair").get<std::string>();
      job.stages = j.at("stages").get<std::vector<std::string>>();
      job.after = j.at("after").get<std::string>();
      job.cost = j.at("cost").get<double>();
      if (job.job != int(jobs.size())) fail_input(path.string(), ": line ", n, " is job ", job.job, ", not ", jobs.size());
      jobs.push_back(job);
    } catch (const json::exception& e) {
      fail_input(path.string(), ": line ", n, ": not a job (", e.what(), "): run tessera plan again");
    }
  }
  if (jobs.empty()) fail_input(path.string(), ": no jobs: run tessera plan again");
  return jobs;
}

}  // namespace tessera::stereo
