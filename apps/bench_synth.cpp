// `tessera bench synth`: renders one synthetic satellite image of size x size
// pixels (pushbroom camera with jitter, ray casting against the scene's DSM,
// sun shading, cast shadows, seasonal vegetation, cars, sensor noise) through
// the streaming engine, the DSM computed on demand per tile window (the scene
// is never in memory whole). Reports the render time and, through the bench
// driver, the process's peak RSS. Target: 5000 x 5000 in under 60 s
// at 2 threads with a peak RSS under 512 MiB.
//
//   --impl tessera   the only implementation;
//   --files          render into a memory-mapped chip in --work-dir instead
//                    of an in-memory image.
#include <cmath>
#include <filesystem>
#include <memory>

#include "bench.hpp"
#include "tessera/core/chip_file.hpp"
#include "tessera/core/error.hpp"
#include "tessera/core/timer.hpp"
#include "tessera/geometry/synth/render.hpp"

namespace tessera::app {
namespace {

using namespace tessera::geometry::synth;

BenchResult bench_render(const BenchArgs& args) {
  if (args.size < 16) fail_input("bench synth: --size ", args.size, " must be at least 16");
  SceneOptions so;
  so.seed = 1;
  // The scene covers the image footprint at 20 deg off nadir with a margin.
  so.size_m = static_cast<double>(args.size) * so.gsd_m * 1.3 + 60.0;
  const Scene scene(so);
  PushbroomOptions po;
  po.target = Geodetic{so.centre_lon_deg, so.centre_lat_deg, so.base_height_m};
  po.off_nadir_deg = 20;
  po.satellite_azimuth_deg = 135;
  po.width = po.height = args.size;
  po.jitter = default_jitter(1);
  const PushbroomCamera camera(po);
  RenderOptions ro;
  ro.when = DateTime{2015, 6, 15, 16.0};
  StreamOptions stream;
  stream.tile_width = stream.tile_height = args.tile;
  stream.threads = args.threads;
  stream.memory_budget = args.budget_bytes;
  const SceneRaster dsm(scene, SceneBand::Dsm);

  std::unique_ptr<ChipFile> chip;
  std::unique_ptr<ImageRaster<std::uint16_t>> memory;
  RasterSink* out = nullptr;
  if (args.files) {
    ChipInfo info;
    info.width = info.height = args.size;
    info.type = PixelType::U16;
    info.block_width = info.block_height = args.tile;
    const std::filesystem::path dir = args.work_dir.empty() ? std::filesystem::temp_directory_path() : std::filesystem::path(args.work_dir);
    chip = ChipFile::create(dir / "bench_synth.chip", info);
    out = chip.get();
  } else {
    memory = std::make_unique<ImageRaster<std::uint16_t>>(args.size, args.size, 1);
    out = memory.get();
  }
  const Stopwatch timer;
  const RenderSummary summary = render_image(scene, dsm, camera, ro, *out, stream);
  BenchResult r;
  r.seconds = timer.seconds();
  r.megapixels = static_cast<double>(args.size) * static_cast<double>(args.size) / 1e6;
  r.extra["tiles"] = summary.stream.tiles;
  r.extra["accounted_peak_mb"] = static_cast<double>(summary.stream.accounted_peak) / (1 << 20);
  r.extra["shadowed_share"] = static_cast<double>(summary.shadowed) / static_cast<double>(summary.pixels);
  r.extra["scene_buildings"] = scene.summary().buildings;
  r.extra["scene_trees"] = scene.summary().trees;
  r.extra["scene_cells"] = scene.width();
  return r;  // the chip, uncommitted, is removed with its temporary name
}

}  // namespace

void register_synth_bench_cases() {
  register_bench_case({"synth", {"tessera"},
                       "render one size x size synthetic pushbroom image (ray casting, shading, shadows), DSM on demand",
                       bench_render});
}

}  // namespace tessera::app
