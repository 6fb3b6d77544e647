// libtessera-gdal.so's entry point: registers the commands and bench cases
// that need GDAL (see plugins.hpp) on the executable's CLI11 app.
//
// The bench_<topic>.cpp files in this library call register_bench_case();
// here it forwards to the executable's registry (bench.cpp), handed over by
// tessera_gdal_register_bench_cases(), so the cases land in the one registry
// that `tessera bench` looks up. tests/raster/cli_test.cpp checks the names
// against kGdalCommands / kGdalBenchKernels, the lists `tessera --help` shows
// when this library is not loaded.
#include <opencv2/core/utility.hpp>

#include "bench.hpp"
#include "commands.hpp"
#include "plugins.hpp"
#include "tessera/core/error.hpp"
#include "tessera/raster/gdal_io.hpp"

namespace tessera::app {

namespace {
BenchRegistrar g_registrar = nullptr;
}  // namespace

void apply_gdal_process_settings(const EngineFlags& flags) {
  raster::set_gdal_cache_bytes(flags.gdal_cache_bytes());
  cv::setNumThreads(1);
}

void register_bench_case(BenchCase c) {
  TESSERA_ASSERT(g_registrar != nullptr, "bench case '", c.kernel, "' registered before the library was loaded");
  g_registrar(std::move(c));
}

// The bench_<topic>.cpp files of this library.
void register_sgm_bench_cases();
void register_geometry_bench_cases();
void register_synth_bench_cases();
void register_dsm_bench_cases();

}  // namespace tessera::app

void tessera_gdal_register_commands(CLI::App& app) {
  using namespace tessera::app;
  register_raster_gdal_commands(app);
  register_match_commands(app);
  register_rpc_commands(app);
  register_rectify_commands(app);
  register_synth_commands(app);
  register_dsm_commands(app);
  register_fuse_commands(app);
  register_align_commands(app);
  register_truth_commands(app);
  register_pairs_commands(app);
  register_adjust_commands(app);
  register_toa_commands(app);
  register_keypoints_commands(app);
  register_chips_commands(app);
  register_run_commands(app);
  register_masks_commands(app);
  register_export_commands(app);
  register_eval_commands(app);
  register_lidar_commands(app);
  register_demo_commands(app);
}

void tessera_gdal_register_bench_cases(tessera::app::BenchRegistrar registrar) {
  using namespace tessera::app;
  g_registrar = registrar;
  register_sgm_bench_cases();
  register_geometry_bench_cases();
  register_synth_bench_cases();
  register_dsm_bench_cases();
}
