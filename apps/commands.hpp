// The `tessera` command's subcommands. Each topic registers its subcommands
// on the top-level CLI11 app from its own file (<topic>_commands.cpp); main.cpp
// calls every register_* function listed here. A subcommand is thin: parse
// and validate options, call the library, print a summary, and report any
// error as "tessera <cmd>: <message>" with a non-zero exit (main.cpp).
//
// Two binaries share these declarations (plugins.hpp): the executable
// registers bench and remap itself; libtessera-gdal.so registers the rest
// (gdal_plugin.cpp) when main() loads it; its bench cases are loaded by
// `tessera bench` when asked for one of them.
#pragma once

#include <CLI/CLI.hpp>

#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "tessera/core/stream.hpp"
#include "tessera/core/timer.hpp"

namespace tessera::app {

// Options shared by every streaming command (engine_flags.cpp): the memory budget (parsed with
// parse_byte_size, e.g. "512M") and the number of worker threads (0 = all cores).
struct EngineFlags {
  std::string memory = "512M";
  int threads = 0;
  std::int64_t memory_bytes() const;
  // What a command that reads or writes through GDAL gives GDAL's block
  // cache out of --memory: an eighth of it, at most 16 MiB.
  std::int64_t gdal_cache_bytes() const;
  // The engine's share: --threads, and --memory less the GDAL cache when
  // the command uses GDAL.
  StreamOptions stream(bool uses_gdal) const;
};
void add_engine_flags(CLI::App& cmd, EngineFlags& flags);

// The bounds every command puts on its options: --memory at least 1 MiB;
// --threads 0 (all cores) up
// to max_threads() (4 x this machine's hardware threads, at least 16: more
// only costs memory, and TBB fails beyond 65536); --tile from 16 to 65536
// pixels (smaller tiles are all halo and take hours); --out never empty
// (it would write into the current folder).
int max_threads();
// --memory: a byte size (parse_byte_size) of at least kMinMemoryBudget;
// whether a command fits in it is the engine's plan's to say.
inline constexpr std::int64_t kMinMemoryBudget = 1024 * 1024;
CLI::Validator memory_size();
inline constexpr std::int64_t kMinTileSide = 16, kMaxTileSide = 65536;
CLI::Validator thread_count();
CLI::Validator tile_side();
CLI::Validator non_empty_path();

// Refuses, before anything is written, outputs that would destroy data:
// an output that is one of the inputs (the same file after following
// links, not just the same name), two outputs that are the same file, and
// an output that exists but is not a regular file (a device, a FIFO, a
// folder) or is a symbolic link (publishing renames over the link itself).
// Empty paths are ignored. Throws InputError naming both files.
void check_outputs(const std::vector<std::string>& inputs, const std::vector<std::string>& outputs);

// The version a manifest records: TESSERA_VERSION and the digest of the
// library that holds this code (libtessera-gdal.so), so that a rebuild with
// other code makes `tessera run` redo its stages.
std::string tool_version();

// Adds to a command's JSON summary what the process measured: peak_rss_mb,
// memory_budget_mb (--memory) and command_seconds (since `watch` started).
void add_process_figures(nlohmann::json& summary, const EngineFlags& flags, const Stopwatch& watch);

// In libtessera-gdal.so, at the start of every command: the process-wide
// settings a command of the tessera tool owns (the library never changes
// them): GDAL's block cache to flags.gdal_cache_bytes(), and OpenCV's own
// threads to one, since the engine's workers are the parallelism (OpenCV's
// TBB arena beside them only competes for the cores).
void apply_gdal_process_settings(const EngineFlags& flags);

// tessera bench KERNEL ... (bench.cpp; executable)
void register_bench_command(CLI::App& app);

// tessera remap (raster_commands.cpp; executable: chip files without GDAL,
// other formats through libtessera-gdal.so)
void register_raster_commands(CLI::App& app);

// tessera convert, quicklook (raster_gdal_commands.cpp; GDAL library)
void register_raster_gdal_commands(CLI::App& app);

// The rest: GDAL library.
// tessera match (match_commands.cpp)
void register_match_commands(CLI::App& app);

// tessera rpc project, localize, triangulate, angles (rpc_commands.cpp)
void register_rpc_commands(CLI::App& app);

// tessera demo: the main job (demo_commands.cpp)
void register_demo_commands(CLI::App& app);

// tessera rectify (rectify_commands.cpp)
void register_rectify_commands(CLI::App& app);

// tessera dsm: the pairwise DSM of a rectified pair (dsm_commands.cpp)
void register_dsm_commands(CLI::App& app);

// tessera fuse: median fusion of DSMs (fuse_commands.cpp)
void register_fuse_commands(CLI::App& app);

// tessera align: LiDAR-to-DSM alignment (align_commands.cpp)
void register_align_commands(CLI::App& app);

// tessera truth: ground-truth disparities from LiDAR (truth_commands.cpp)
void register_truth_commands(CLI::App& app);

// tessera masks: building masks in every view of a pair (masks_commands.cpp)
void register_masks_commands(CLI::App& app);

// tessera export: the benchmark dataset (export_commands.cpp)
void register_export_commands(CLI::App& app);

// tessera eval: matchers scored on a dataset (eval_commands.cpp)
void register_eval_commands(CLI::App& app);

// tessera lidar: a LAS point cloud rasterized (lidar_commands.cpp)
void register_lidar_commands(CLI::App& app);

// tessera run: the whole pipeline on one AOI (run_commands.cpp)
void register_run_commands(CLI::App& app);

// tessera pairs: pair selection (pairs_commands.cpp)
void register_pairs_commands(CLI::App& app);
// tessera adjust: bundle adjustment of RPC biases (adjust_commands.cpp)
void register_adjust_commands(CLI::App& app);
// tessera keypoints: an image's keypoint grid (keypoints_commands.cpp)
void register_keypoints_commands(CLI::App& app);
// tessera toa: top-of-atmosphere reflectance (toa_commands.cpp)
void register_toa_commands(CLI::App& app);
// tessera chips: AOI chips from full scenes (chips_commands.cpp)
void register_chips_commands(CLI::App& app);

// tessera synth: a synthetic AOI with exact truth (synth_commands.cpp)
void register_synth_commands(CLI::App& app);

}  // namespace tessera::app
