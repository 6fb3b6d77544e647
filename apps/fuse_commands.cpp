// tessera fuse DSM... --out FUSED.tif: the per-cell median of many DSMs
// (thin front end over tessera::stereo::write_fused_dsm, fuse.hpp), with
// optional count and NMAD rasters; prints the summary as one JSON line and
// writes it beside the output (FUSED.json).
#include <sys/resource.h>

#include <fstream>
#include <iostream>

#include "commands.hpp"
#include "tessera/core/error.hpp"
#include "tessera/core/timer.hpp"
#include "tessera/core/units.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "tessera/stereo/fuse.hpp"
#include "tessera/stereo/hillshade.hpp"

namespace tessera::app {

namespace {

// Each input stays open while the job runs (one GDAL handle per reading
// thread): raise the soft limit on open files to the hard one, and say so
// when even that cannot hold them.
void allow_open_files(std::size_t inputs, int threads) {
  rlimit lim{};
  if (getrlimit(RLIMIT_NOFILE, &lim) != 0) return;
  const rlim_t wanted = static_cast<rlim_t>(inputs) * static_cast<rlim_t>(std::max(threads, 1) + 1) + 64;
  if (lim.rlim_cur >= wanted) return;
  lim.rlim_cur = std::min(lim.rlim_max, std::max(wanted, lim.rlim_cur));
  setrlimit(RLIMIT_NOFILE, &lim);
  if (lim.rlim_cur < wanted)
    fail_input("fuse: ", inputs, " inputs need about ", wanted, " open files, and this process may open ", lim.rlim_cur,
               " (raise `ulimit -n`)");
}

}  // namespace

void register_fuse_commands(CLI::App& app) {
  auto* cmd = app.add_subcommand("fuse", "Median fusion of DSMs (per cell), with count and NMAD rasters");
  struct Args {
    std::vector<std::string> inputs;
    std::string list, out, counts, nmad, like, hillshade;
    int min_count = 1;
    i64 tile = 500;
    bool cog = false;
    EngineFlags engine;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("DSM", a->inputs, "Input DSMs (GeoTIFFs on UTM grids)");
  cmd->add_option("--list", a->list, "A text file naming more input DSMs, one per line")->check(CLI::ExistingFile);
  cmd->add_option("--out", a->out, "Output fused DSM GeoTIFF (float32, NaN nodata)")->required()->check(non_empty_path());
  cmd->add_option("--counts", a->counts, "Also write the valid heights per cell (uint16)");
  cmd->add_option("--nmad", a->nmad, "Also write the heights' NMAD per cell (float32, m)");
  cmd->add_option("--like", a->like, "Output grid of this raster (default: the inputs' union on the first's cells)")
      ->check(CLI::ExistingFile);
  cmd->add_option("--hillshade", a->hillshade, "Also write a hillshade PNG quicklook of the fused DSM");
  cmd->add_option("--min-count", a->min_count, "Cells with fewer valid heights stay NaN")->capture_default_str();
  cmd->add_option("--tile", a->tile, "Tile side in cells (the engine shrinks it for many inputs)")->check(tile_side())->capture_default_str();
  cmd->add_flag("--cog", a->cog, "Write Cloud Optimized GeoTIFFs (with overviews)");
  add_engine_flags(*cmd, a->engine);
  cmd->callback([a] {
    const Stopwatch watch;
    std::vector<std::filesystem::path> inputs(a->inputs.begin(), a->inputs.end());
    if (!a->list.empty()) {
      std::ifstream in(a->list);
      for (std::string line; std::getline(in, line);)
        if (!line.empty()) inputs.emplace_back(line);
    }
    if (inputs.empty()) fail_input("fuse: no input DSMs (give them as arguments or with --list)");
    {
      std::vector<std::string> in_names(inputs.begin(), inputs.end());
      in_names.push_back(a->like);
      check_outputs(in_names, {a->out, std::filesystem::path(a->out).replace_extension(".json").string(), a->counts,
                               a->nmad, a->hillshade});
    }
    apply_gdal_process_settings(a->engine);
    // Each input's blocks are read about once, so GDAL's block cache holds
    // little worth keeping and costs memory per input: 4 MiB of the share
    // the flags reserve for it (50 inputs at --memory 128M: peak RSS 195 ->
    // 180 MiB, and 10 % faster).
    raster::set_gdal_cache_bytes(std::min<std::int64_t>(a->engine.gdal_cache_bytes(), 4 * MiB));
    stereo::FuseOptions o;
    o.stream = a->engine.stream(/*uses_gdal=*/true);
    o.cog = a->cog;
    o.stream.tile_width = o.stream.tile_height = a->tile;
    o.min_count = a->min_count;
    if (!a->like.empty()) o.grid = geometry::read_dsm_grid(a->like);
    allow_open_files(inputs.size(), o.stream.resolved_threads());
    const stereo::FuseSummary s = stereo::write_fused_dsm(inputs, a->out, a->counts, a->nmad, o);
    if (!a->hillshade.empty()) {
      const auto fused = raster::GdalSource::open(a->out);
      stereo::write_hillshade_png(*fused, s.grid.dx, s.grid.dy, a->hillshade, o.stream);
    }
    nlohmann::json j = s.to_json();
    add_process_figures(j, a->engine, watch);
    std::cout << j.dump() << "\n";
  });
}

}  // namespace tessera::app
