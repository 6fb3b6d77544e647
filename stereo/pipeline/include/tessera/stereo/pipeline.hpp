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
//   eval     the matchers scored on it                       -> eval/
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
// start of a run.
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

struct PipelineOptions {
  std::filesystem::path out_dir;
  std::string from, to;    // empty: first, last
  StreamOptions stream;    // budget and threads of every stage (its progress callback is the pipeline's)
  std::string tool_version = "unknown";  // recorded in manifests: another version reruns everything
  std::function<void(const PipelineEvent&)> on_event;  // may be empty
};

struct PipelineSummary {
  int ran = 0, skipped = 0;
  double seconds = 0;
  nlohmann::json report;  // summary.json
};

PipelineSummary run_pipeline(const PipelineConfig& config, const PipelineOptions& options);

}  // namespace tessera::stereo
