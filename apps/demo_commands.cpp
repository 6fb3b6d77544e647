// tessera demo: the main job on the embedded default input. A synthetic AOI
// (stereo/synth: 4 images over five months, RPCs fitted to jittered
// pushbroom cameras, a LiDAR with noise, gaps and a known shift, exact
// truth) is written, then `tessera run` runs the whole pipeline on its
// aoi.json (stereo/pipeline: pair selection, rectification, SGM, pairwise
// DSMs, fusion, LiDAR alignment, ground truth and masks, the dataset, the
// evaluation, the report), and the figures that the synthetic truth can
// check are printed: each pair's rectification error, its ground truth
// against the renderer's exact correspondences, the matcher's bad-1, and
// the LiDAR shift recovered against the one injected.
//
// Output folder:
//   aoi/      the synthetic AOI (tessera synth's layout; aoi.json is the run's configuration)
//   run/      the run (pipeline.hpp): run/dataset/, run/report/index.html, run/summary.json
//   demo.json the printed figures
// A rerun resumes: the AOI is kept when it was made with the same options
// (aoi/demo_aoi.json records them), and the run skips what is up to date.
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>

#include "commands.hpp"
#include "tessera/core/atomic_file.hpp"
#include "tessera/core/units.hpp"
#include "tessera/stereo/pipeline.hpp"
#include "tessera/stereo/rectified_pair.hpp"
#include "tessera/stereo/synthetic_aoi.hpp"

namespace tessera::app {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

struct DemoArgs {
  std::string out = "tessera-demo";
  i64 size = 800;
  int images = 4;
  std::uint64_t seed = 1;
  bool bias = false;
  bool quiet = false;
  EngineFlags engine;
};

// The AOI, unless the folder already holds the one these options make.
void write_aoi(const DemoArgs& a, const fs::path& dir, const StreamOptions& so) {
  const json wanted = {{"size", a.size}, {"images", a.images}, {"seed", a.seed}, {"bias", a.bias}};
  const fs::path stamp = dir / "demo_aoi.json";
  if (fs::exists(stamp) && fs::exists(dir / "aoi.json")) {
    std::ifstream in(stamp);
    const json had = json::parse(in, nullptr, /*allow_exceptions=*/false);
    if (had == wanted) return;
  }
  std::error_code ec;
  fs::remove(stamp, ec);
  stereo::SyntheticAoiOptions o;
  o.out_dir = dir;
  o.size = a.size;
  o.images = a.images;
  o.seed = a.seed;
  o.inject_bias = a.bias;
  o.stream = so;
  const stereo::SyntheticAoiSummary s = stereo::write_synthetic_aoi(o);
  if (!a.quiet) std::cerr << s.brief() << "\n";
  write_file_atomically(stamp, wanted.dump(2) + "\n");
}

double number(const json& j, std::initializer_list<const char*> path) {
  const json* p = &j;
  for (const char* k : path) {
    if (!p->is_object() || !p->contains(k) || (*p)[k].is_null()) return std::nan("");
    p = &(*p)[k];
  }
  return p->is_number() ? p->get<double>() : std::nan("");
}

void run_demo(const DemoArgs& a) {
  if (a.out.empty()) fail_input("demo: --out must not be empty");
  const Stopwatch watch;
  const fs::path out = fs::absolute(a.out);
  apply_gdal_process_settings(a.engine);
  const StreamOptions so = a.engine.stream(/*uses_gdal=*/true);
  write_aoi(a, out / "aoi", so);

  stereo::PipelineOptions po;
  po.out_dir = out / "run";
  po.stream = so;
  po.tool_version = tool_version();
  po.on_event = [quiet = a.quiet](const stereo::PipelineEvent& e) {
    if (quiet || (e.kind != stereo::PipelineEvent::Kind::Done && e.kind != stereo::PipelineEvent::Kind::Skip)) return;
    std::cerr << "  " << e.stage << (e.item.empty() ? "" : " " + e.item)
              << (e.kind == stereo::PipelineEvent::Kind::Skip ? ": up to date" : ": done") << "\n";
  };
  const stereo::PipelineSummary run = stereo::run_pipeline(stereo::read_pipeline_config(out / "aoi" / "aoi.json"), po);
  const json& report = run.report;
  const json truth = stereo::read_json_file(out / "aoi" / "truth" / "truth.json", " (tessera synth writes it)");

  // Per pair: what the exact truth checks.
  json pairs = json::array();
  for (const json& p : report["pairs"]) {
    const std::string id = p["id"].get<std::string>();
    const json& pp = report["per_pair"][id];
    json sgm = nullptr;
    for (const json& r : report["evaluation"]["per_pair"])
      if (r["pair"] == id && r["matcher"] == "sgm") sgm = r["all"];
    pairs.push_back({{"pair", id},
                     {"time_difference_days", p["time_difference_days"]},
                     {"intersection_angle_deg", p["intersection_angle_deg"]},
                     {"rectification_error_mean_px", number(pp, {"rectify", "rectification_error_px", "mean"})},
                     {"truth_vs_exact_median_px", number(pp, {"truth", "exact_truth", "median_abs_px"})},
                     {"truth_vs_exact_within_1px", number(pp, {"truth", "exact_truth", "within_1px"})},
                     {"sgm_bad1", number(sgm, {"bad1"})},
                     {"sgm_density", number(sgm, {"density"})}});
  }
  const json& align = report["stages"]["align"]["summary"];
  const json shift = {{"recovered", align["shift_m"]}, {"injected", truth["lidar_shift_m"]}};
  const json figures = {{"aoi", (out / "aoi").string()},
                        {"size_px", a.size},
                        {"images", a.images},
                        {"rpc_biases_injected", a.bias},
                        {"pairs", pairs},
                        {"lidar_shift_m", shift},
                        {"lidar_after_alignment_median_abs_m", number(align, {"after", "median_abs_m"})},
                        {"stages_ran", run.ran},
                        {"stages_skipped", run.skipped},
                        {"seconds", watch.seconds()},
                        {"peak_rss_mb", peak_rss_mib()},
                        {"memory_budget_mb", double(a.engine.memory_bytes()) / double(MiB)},
                        {"report", (out / "run" / "report" / "index.html").string()},
                        {"dataset", (out / "run" / "dataset").string()}};
  write_file_atomically(out / "demo.json", figures.dump(2) + "\n");

  std::cout << std::fixed << std::setprecision(3);
  std::cout << "tessera demo: a synthetic AOI of " << a.images << " images, " << a.size << " x " << a.size
            << " px, RPC biases " << (a.bias ? "injected (the run's adjust stage corrects them)" : "none (--bias injects them)") << "\n";
  std::cout << "  pair                 days  angle  rect.err  truth-vs-exact  within 1px  SGM bad-1  density\n";
  for (const json& p : pairs) {
    std::cout << "  " << std::left << std::setw(20) << p["pair"].get<std::string>() << std::right << std::setprecision(0)
              << std::setw(5) << p["time_difference_days"].get<double>() << std::setprecision(1) << std::setw(7)
              << p["intersection_angle_deg"].get<double>() << std::setprecision(3) << std::setw(10)
              << p["rectification_error_mean_px"].get<double>() << std::setw(16)
              << p["truth_vs_exact_median_px"].get<double>() << std::setprecision(1) << std::setw(11)
              << 100 * p["truth_vs_exact_within_1px"].get<double>() << "%" << std::setw(10)
              << 100 * p["sgm_bad1"].get<double>() << "%" << std::setw(8) << 100 * p["sgm_density"].get<double>()
              << "%\n";
  }
  std::cout << std::setprecision(2) << "  LiDAR shift (m): recovered dx " << number(shift, {"recovered", "dx"}) << " dy "
            << number(shift, {"recovered", "dy"}) << " dz " << number(shift, {"recovered", "dz"}) << "; injected dx "
            << number(shift, {"injected", "dx"}) << " dy " << number(shift, {"injected", "dy"}) << " dz "
            << number(shift, {"injected", "dz"}) << "\n";
  std::cout << "  (rect.err: the paper's rectification error, mean |y_ref - y_sec|; truth-vs-exact: median "
               "|D_truth - D_exact| px; bad-1 with holes as errors)\n";
  std::cout << std::setprecision(1) << "  " << watch.seconds() << " s, peak memory " << peak_rss_mib()
            << " MiB (--memory " << a.engine.memory_bytes() / MiB << "M); " << run.ran << " stages ran, "
            << run.skipped << " up to date\n";
  std::cout << "  report:  " << (out / "run" / "report" / "index.html").string() << "\n";
  std::cout << "  dataset: " << (out / "run" / "dataset").string() << "\n";
}

}  // namespace

void register_demo_commands(CLI::App& app) {
  auto* cmd = app.add_subcommand("demo", "The main job on a synthetic AOI: render, run the pipeline, report");
  auto a = std::make_shared<DemoArgs>();
  cmd->add_option("--out", a->out, "Output folder (a rerun resumes in it)")->capture_default_str();
  cmd->add_option("--size", a->size, "Image side in pixels")->capture_default_str();
  cmd->add_option("--images", a->images, "Images of the AOI (pairs: all those the selection keeps)")
      ->capture_default_str();
  cmd->add_option("--seed", a->seed, "Scene seed")->capture_default_str();
  cmd->add_flag("--bias", a->bias, "Inject RPC biases into the images (as real RPCs have)");
  cmd->add_flag("--quiet", a->quiet, "No progress on stderr");
  add_engine_flags(*cmd, a->engine);
  cmd->callback([a] { run_demo(*a); });
}

}  // namespace tessera::app
