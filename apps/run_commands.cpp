// tessera run CONFIG.json --out DIR: the whole pipeline on one AOI
// (thin front end over tessera::stereo::run_pipeline, pipeline.hpp), resumable:
// a rerun skips what is up to date. Progress on stderr: on a terminal one
// line per stage item with a bar and an ETA, redrawn in place; otherwise
// plain timestamped lines when an item starts, is skipped or is done; the
// ETA of a per-pair stage from the mean time of the pairs it has done;
// nothing with --quiet. At the end the summary's main figures on stdout.
//   tessera run CONFIG.json --print-config   the resolved configuration
#include <unistd.h>

#include <chrono>
#include <ctime>
#include <iomanip>
#include <iostream>
#include <sstream>

#include "commands.hpp"
#include "tessera/stereo/pipeline.hpp"

namespace tessera::app {

namespace {

std::string clock_now() {
  const std::time_t t = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  std::tm tm{};
  localtime_r(&t, &tm);
  std::ostringstream s;
  s << std::put_time(&tm, "%H:%M:%S");
  return s.str();
}

// Draws the pipeline's events on stderr.
class ProgressView {
 public:
  ProgressView(bool quiet) : quiet_(quiet), terminal_(::isatty(STDERR_FILENO) == 1) {}

  void operator()(const stereo::PipelineEvent& e) {
    if (quiet_) return;
    using Kind = stereo::PipelineEvent::Kind;
    const std::string name = e.stage + (e.item.empty() ? "" : " " + e.item) +
                             (e.count > 1 ? " (" + std::to_string(e.index + 1) + "/" + std::to_string(e.count) + ")" : "");
    std::ostringstream line;
    line << std::fixed << std::setprecision(1);
    if (e.stage != stage_) stage_ = e.stage, stage_seconds_ = 0, stage_items_ = 0;
    switch (e.kind) {
      case Kind::Start:
        watch_.restart();
        if (!terminal_) std::cerr << "[" << clock_now() << "] " << name << ": start" << stage_eta(e) << "\n";
        return;
      case Kind::Skip:
        line << "[" << clock_now() << "] " << name << ": up to date";
        break;
      case Kind::Done:
        stage_seconds_ += e.seconds, ++stage_items_;
        line << "[" << clock_now() << "] " << name << ": done in " << e.seconds << " s";
        break;
      case Kind::Progress: {
        if (!terminal_ || e.tiles_total <= 0) return;
        const double f = double(e.tiles_done) / double(e.tiles_total);
        const int width = 24, filled = int(f * width);
        const double elapsed = watch_.seconds();
        line << name << " [" << std::string(std::size_t(filled), '#') << std::string(std::size_t(width - filled), '.')
             << "] " << e.tiles_done << "/" << e.tiles_total << " tiles";
        if (f > 0.05 && f < 1) line << ", step ETA " << std::setprecision(0) << elapsed * (1 - f) / f << " s";
        line << stage_eta(e);
        std::cerr << "\r\033[K" << line.str() << std::flush;
        return;
      }
    }
    std::cerr << (terminal_ ? "\r\033[K" : "") << line.str() << "\n";
  }

 private:
  // The stage's remaining items at the mean time of those it has run.
  std::string stage_eta(const stereo::PipelineEvent& e) const {
    if (e.count <= 1 || stage_items_ == 0) return "";
    std::ostringstream s;
    s << std::fixed << std::setprecision(0) << " (stage ETA " << stage_seconds_ / stage_items_ * (e.count - e.index)
      << " s)";
    return s.str();
  }
  bool quiet_, terminal_;
  Stopwatch watch_;
  std::string stage_;
  double stage_seconds_ = 0;
  int stage_items_ = 0;
};

}  // namespace

void register_run_commands(CLI::App& app) {
  auto* cmd = app.add_subcommand("run", "The whole pipeline on one AOI configuration (resumable)");
  struct Args {
    std::string config, out, from, to;
    bool print_config = false, quiet = false;
    EngineFlags engine;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("CONFIG", a->config, "AOI configuration (JSON; the aoi.json tessera synth writes is one)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--out", a->out, "Run folder (created if missing; a rerun resumes in it)");
  cmd->add_option("--from", a->from, "Rerun from this stage on (pairs, rectify, match, dsm, fuse, align, truth, export, "
                                     "eval, report)");
  cmd->add_option("--to", a->to, "Stop after this stage");
  cmd->add_flag("--print-config", a->print_config, "Print the resolved configuration (every option) and exit");
  cmd->add_flag("--quiet", a->quiet, "No progress on stderr");
  add_engine_flags(*cmd, a->engine);
  cmd->callback([a] {
    const stereo::PipelineConfig config = stereo::read_pipeline_config(a->config);
    if (a->print_config) {
      std::cout << config.to_json().dump(2) << "\n";
      return;
    }
    if (a->out.empty()) fail_input("run: give the run folder with --out DIR");
    apply_gdal_process_settings(a->engine);
    stereo::PipelineOptions o;
    o.out_dir = a->out;
    o.from = a->from;
    o.to = a->to;
    o.stream = a->engine.stream(/*uses_gdal=*/true);
    o.tool_version = tool_version();
    ProgressView view(a->quiet);
    o.on_event = [&view](const stereo::PipelineEvent& e) { view(e); };
    const stereo::PipelineSummary s = stereo::run_pipeline(config, o);
    nlohmann::json j = {{"ran", s.ran}, {"skipped", s.skipped}, {"seconds", s.seconds},
                        {"summary", (std::filesystem::path(a->out) / "summary.json").string()}};
    if (s.report.contains("pairs")) j["pairs"] = s.report["pairs"].size();
    if (s.report.contains("peak_rss_mib")) j["peak_rss_mib"] = s.report["peak_rss_mib"];
    std::cout << j.dump() << "\n";
  });
}

}  // namespace tessera::app
