// tessera run CONFIG.json --out DIR: the whole pipeline on one AOI
// (thin front end over tessera::stereo::run_pipeline, pipeline.hpp), resumable:
// a rerun skips what is up to date. Progress on stderr: on a terminal one
// line per stage item with a bar and an ETA, redrawn in place; otherwise
// plain timestamped lines when an item starts, is skipped or is done; the
// ETA of a per-pair stage from the mean time of the pairs it has done;
// nothing with --quiet. At the end the summary's main figures on stdout.
//   tessera run CONFIG.json --print-config   the resolved configuration
//   mpirun -np N tessera run CONFIG.json --out DIR
//                    the ranks share the run (pipeline.hpp; apps/mpi_session.hpp):
//                    each prints its progress with "rank R:" in front, rank 0
//                    the summary; a rank that fails prints the error with
//                    its rank and stops the whole job (MPI_Abort)
//   tessera plan CONFIG.json --out DIR   the stages up to pairs, then the
//                    job list DIR/jobs.jsonl (one line per job)
//   tessera run CONFIG.json --out DIR --job K   job K of that list alone
// (docs/cluster.md: Slurm job arrays, GNU parallel, mpirun.)
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <ctime>
#include <iomanip>
#include <iostream>
#include <sstream>

#include "commands.hpp"
#include "mpi_session.hpp"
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
  // prefix: put before every line ("rank 1: "); a prefixed view never redraws in place.
  explicit ProgressView(bool quiet, std::string prefix = "")
      : quiet_(quiet), terminal_(prefix.empty() && ::isatty(STDERR_FILENO) == 1), prefix_(std::move(prefix)) {}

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
        if (!terminal_) std::cerr << prefix_ << "[" << clock_now() << "] " << name << ": start" << stage_eta(e) << "\n";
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
    std::cerr << (terminal_ ? "\r\033[K" : prefix_) << line.str() << "\n";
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
  std::string prefix_;
  Stopwatch watch_;
  std::string stage_;
  double stage_seconds_ = 0;
  int stage_items_ = 0;
};

}  // namespace

// The pipeline options every run and plan share.
stereo::PipelineOptions pipeline_options(const std::string& out, EngineFlags& engine) {
  if (out.empty()) fail_input("give the run folder with --out DIR");
  apply_gdal_process_settings(engine);
  stereo::PipelineOptions o;
  o.out_dir = out;
  o.stream = engine.stream(/*uses_gdal=*/true);
  o.tool_version = tool_version();
  return o;
}

// Runs the pipeline shared by the MPI ranks; returns rank 0's summary line
// (empty on the other ranks).
std::string run_on_ranks(const stereo::PipelineConfig& config, stereo::PipelineOptions o, MpiSession& mpi, bool quiet) {
  o.share.rank = mpi.rank();
  o.share.ranks = mpi.size();
  o.share.claim = [&mpi](int group, int count) { return mpi.claim(group, count); };
  o.share.barrier = [&mpi] { mpi.barrier(); };
  ProgressView view(quiet, "rank " + std::to_string(mpi.rank()) + ": ");
  o.on_event = [&view](const stereo::PipelineEvent& e) { view(e); };
  stereo::PipelineSummary s;
  try {
    s = stereo::run_pipeline(config, o);
  } catch (const std::exception& e) {
    // Every rank stops: the others may be waiting for this one.
    // One write, so that the launcher's own lines do not cut into it.
    const std::string line =
        "tessera: error: rank " + std::to_string(mpi.rank()) + " of " + std::to_string(mpi.size()) + ": " + e.what() + "\n";
    std::fwrite(line.data(), 1, line.size(), stderr);
    std::fflush(stderr);
    mpi.abort(1);
  }
  const long ran = mpi.sum(s.ran), skipped = mpi.sum(s.skipped);
  if (mpi.rank() != 0) return "";
  nlohmann::json j = {{"ran", ran}, {"skipped", skipped}, {"seconds", s.seconds}, {"ranks", mpi.size()},
                      {"summary", (o.out_dir / "summary.json").string()}};
  if (s.report.contains("pairs")) j["pairs"] = s.report["pairs"].size();
  if (s.report.contains("peak_rss_mib")) j["peak_rss_mib"] = s.report["peak_rss_mib"];
  return j.dump();
}

void register_plan_command(CLI::App& app) {
  auto* cmd = app.add_subcommand("plan", "Run the stages up to pairs, then write the job list for job arrays");
  struct Args {
    std::string config, out;
    bool quiet = false;
    EngineFlags engine;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("CONFIG", a->config, "AOI configuration (JSON)")->required()->check(CLI::ExistingFile);
  cmd->add_option("--out", a->out, "Run folder (created if missing); the job list is DIR/jobs.jsonl");
  cmd->add_flag("--quiet", a->quiet, "No progress on stderr");
  add_engine_flags(*cmd, a->engine);
  cmd->callback([a] {
    const stereo::PipelineConfig config = stereo::read_pipeline_config(a->config);
    stereo::PipelineOptions o = pipeline_options(a->out, a->engine);
    ProgressView view(a->quiet);
    o.on_event = [&view](const stereo::PipelineEvent& e) { view(e); };
    const std::vector<stereo::PipelineJob> jobs = stereo::plan_pipeline(config, o);
    const std::size_t p = jobs.size() / 3;  // three groups of one job per pair
    const std::string run = "tessera run " + a->config + " --out " + a->out;
    std::cout << jobs.size() << " jobs in " << (std::filesystem::path(a->out) / "jobs.jsonl").string()
              << ", each run as   " << run << " --job K\n"
              << "  jobs 0-" << p - 1 << ":  rectify, match, dsm of one pair each\n"
              << "  then          " << run << " --to align\n"
              << "  jobs " << p << "-" << 2 * p - 1 << ":  truth of one pair each\n"
              << "  then          " << run << " --to export\n"
              << "  jobs " << 2 * p << "-" << 3 * p - 1 << ": score of one pair each\n"
              << "  then          " << run << "\n";
  });
}

void register_run_commands(CLI::App& app) {
  register_plan_command(app);
  auto* cmd = app.add_subcommand("run", "The whole pipeline on one AOI configuration (resumable)");
  struct Args {
    std::string config, out, from, to;
    int job = -1;
    bool print_config = false, quiet = false;
    EngineFlags engine;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("CONFIG", a->config, "AOI configuration (JSON; the aoi.json tessera synth writes is one)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--out", a->out, "Run folder (created if missing; a rerun resumes in it)");
  cmd->add_option("--from", a->from, "Rerun from this stage on (pairs, rectify, match, dsm, fuse, align, truth, export, "
                                     "score, eval, report)");
  cmd->add_option("--to", a->to, "Stop after this stage");
  cmd->add_option("--job", a->job, "Run only job K of the job list tessera plan wrote (DIR/jobs.jsonl)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_flag("--print-config", a->print_config, "Print the resolved configuration (every option) and exit");
  cmd->add_flag("--quiet", a->quiet, "No progress on stderr");
  add_engine_flags(*cmd, a->engine);
  cmd->callback([a] {
    const stereo::PipelineConfig config = stereo::read_pipeline_config(a->config);
    if (a->print_config) {
      std::cout << config.to_json().dump(2) << "\n";
      return;
    }
    if (a->job >= 0 && (!a->from.empty() || !a->to.empty())) fail_input("run: --job runs one job: no --from or --to");
    stereo::PipelineOptions o = pipeline_options(a->out, a->engine);
    o.from = a->from;
    o.to = a->to;
    o.job = a->job;
    if (const std::unique_ptr<MpiSession> mpi = start_mpi_if_launched()) {
      if (a->job >= 0) fail_input("run: --job runs one job in one process, not under mpirun -np ", mpi->size());
      const std::string line = run_on_ranks(config, o, *mpi, a->quiet);
      if (!line.empty()) std::cout << line << "\n" << std::flush;
      return;
    }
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
