// `tessera run`: the paper's pipeline on one AOI configuration
// (pipeline_config.hpp), in bounded memory, resumable.
//
// Stages, in order (per pair: once for every selected pair):
//   chips    with full scenes in the configuration: each cut to
//            the AOI polygon (chips.hpp); the chips are the
//            images of every later stage                    -> chips/<id>.tif, _RPC.TXT, .IMD, chips.json
//   toa      per image, when toa.enabled: top-of-atmosphere
//            reflectance (toa.hpp); the later stages use it -> toa/<id>.tif
//   adjust   the bundle adjustment of the RPC biases
//            (bundle_adjust.hpp; unless adjust.enabled is
//            false): every later stage uses its RPCs         -> adjust/rpcs.json, adjust.json, <id>.RPB
//   pairs    pair selection (pair_selection.hpp)             -> pairs.json
//   rectify  per pair, tile-to-chip rectification            -> pairs/<id>/rect/
//   match    per pair, SGM with the plan's per-tile ranges   -> pairs/<id>/disparity.tif (+ .png quicklook)
//   dsm      per pair, the pairwise DSM                      -> pairs/<id>/dsm.tif, dsm.json
//   fuse     the median of the pairwise DSMs                 -> fused/dsm.tif, counts.tif, nmad.tif, dsm.json,
//                                                               hillshade.png
//   align    the LiDAR aligned to the fused DSM              -> aligned/lidar.tif, lidar.json
//   truth    per pair, ground truth both ways and the
//            building masks from the aligned LiDAR            -> pairs/<id>/truth/
//   export   the benchmark dataset                           -> dataset/
//   score    per pair, the matchers run and scored on the
//            dataset's pair (dataset_eval.hpp)               -> scores/<id>.json
//   eval     the scores pooled (by time difference, ...)     -> eval/
//   report   every stage's figures, time and memory          -> summary.json
// (The same chips and reflectance are commands of their own too, `tessera
// chips` and `tessera toa`.)
//
// Resume: every stage writes its outputs atomically and then its manifest
// (manifests/<stage>[@<pair>].json; stage_manifest.hpp in src/ says what it
// holds). A rerun skips every stage whose manifest matches its options,
// inputs and outputs, and runs the rest; a stage about to run removes its
// manifest, then its old outputs. So a run killed at any point and run again
// ends with the outputs an uninterrupted run writes (the JSON figures that
// are timings aside). Temporary files of dead processes are removed at the
// start and at the end of a run.
//
// --from STAGE reruns STAGE and every later one even when up to date (the
// earlier ones must be up to date: InputError naming the first that is
// not); --to STAGE stops after it.
//
// The run folder also holds config.json (the resolved configuration) and
// log.jsonl (one JSON object per line per stage event: start, skip, done,
// with times).
//
// Memory: every stage streams under options.stream.memory_budget; stages run
// one after another in this process. Results do not depend on the thread
// count.
//
// Several processes (PipelineShare: the MPI ranks of `mpirun ... tessera
// run`, apps/mpi_plugin.cpp) run one pipeline together on a shared folder:
// the global stages (chips, adjust, pairs, fuse, align, export, eval,
// report) run on rank 0 only; the per-image stages (toa, keypoints) and the
// per-pair ones are shared out, each rank claiming the next item when it is
// free, the pairs in order of their expected cost, largest first (a pair's
// rectify, match and dsm are one item, its truth another, its score a
// third); every rank waits for all at the end of each group. Each rank keeps its own budget and
// writes its own log (logs/rank-<r>.jsonl; rank 0 log.jsonl). The outputs
// are those of a one-process run, byte for byte (timings aside).
//
// Job arrays without MPI: plan_pipeline (`tessera plan`) runs the stages up
// to pairs and writes the job list (jobs.jsonl, one line per job: a pair's
// rectify + match + dsm, then a pair's truth, then a pair's score, largest
// first within each group); options.job = K (`tessera run --job K`) runs job
// K alone. Jobs of a group are independent; between the groups `--to align`
// (fuse, align) and `--to export` run the global stages, after the last a
// plain run finishes (PipelineJob::after names what each job needs, and a
// job whose prerequisites are not up to date is an InputError saying which
// command to run first).
//
// Failure modes: every stage's own (InputError naming the file or option,
// with the stage and pair in front: "rectify a_b: ..."); an unknown stage
// name for --from/--to.
#pragma once

#include <nlohmann/json.hpp>

#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "tessera/core/stream.hpp"
#include "tessera/stereo/pipeline_config.hpp"

namespace tessera::stereo {

// The stage names in order.
const std::vector<std::string>& pipeline_stages();

struct PipelineEvent {
  enum class Kind { Start, Progress, Skip, Done };
  Kind kind = Kind::Start;
  std::string stage;        // "rectify"
  std::string item;         // the pair id for per-pair stages, else empty
  int index = 0, count = 1; // item index (0-based) and items of the stage
  i64 tiles_done = 0, tiles_total = 0;  // Progress: of the item's current streamed step
  double seconds = 0;       // Done: of the item; Skip: as recorded
};

// Processes sharing one run (see the header comment). The default is one
// process: claim hands out 0, 1, ... in turn, barrier does nothing.
struct PipelineShare {
  int rank = 0, ranks = 1;
  // The next item of group `group` (0, 1, ...: the same sequence of groups on
  // every rank) for this process to run, of `count` items, or -1 when all
  // have been claimed. Every item goes to exactly one process.
  std::function<int(int group, int count)> claim;
  std::function<void()> barrier;  // returns when every process has called it
};

struct PipelineOptions {
  std::filesystem::path out_dir;
  std::string from, to;    // empty: first, last
  StreamOptions stream;    // budget and threads of every stage (its progress callback is the pipeline's)
  std::string tool_version = "unknown";  // recorded in manifests: another version reruns everything
  std::function<void(const PipelineEvent&)> on_event;  // may be empty
  PipelineShare share;     // one process unless set
  int job = -1;            // >= 0: run only this job of the job list (plan_pipeline); from/to unused
};

// One job of the job list: the per-pair stages of one pair.
struct PipelineJob {
  int job = 0;
  std::string pair;                 // the pair id
  std::vector<std::string> stages;  // {"rectify", "match", "dsm"}, {"truth"} or {"score"}
  std::string after;                // the last stage it needs up to date: "pairs", "align" or "export"
  double cost = 0;                  // expected: reference pixels x (expected disparity span + 64)
  nlohmann::json to_json() const;
};

struct PipelineSummary {
  int ran = 0, skipped = 0;
  double seconds = 0;
  nlohmann::json report;  // summary.json
};

PipelineSummary run_pipeline(const PipelineConfig& config, const PipelineOptions& options);

// Runs the stages up to pairs (options.from/to/job unused) and writes the job
// list, out_dir/jobs.jsonl; returns it.
std::vector<PipelineJob> plan_pipeline(const PipelineConfig& config, const PipelineOptions& options);

// The job list plan_pipeline wrote in `out_dir` (InputError naming the file
// when it is missing or damaged).
std::vector<PipelineJob> read_pipeline_jobs(const std::filesystem::path& out_dir);

}  // namespace tessera::stereo
