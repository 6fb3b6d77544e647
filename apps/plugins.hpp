// The `tessera` command's optional libraries, loaded with dlopen on first use.
//
// Why: GDAL drags in about 140 shared libraries (poppler, hdf5, xerces, proj,
// geos, x265, ...) and OpenCV another twenty (X11, GL, LAPACK); linked into
// the executable they cost 0.2-0.6 s and ~50 MB of resident memory before
// main() runs, for every command, also those that never touch them (bench
// engine, bench remap, remap on chip files). So the executable links only
// tessera::core, tessera::raster_kernels, CLI11 and nlohmann-json, and
//   * libtessera-gdal.so   holds every command that needs GDAL (convert,
//                          quicklook, match, rpc, rectify, synth, demo), the
//                          bench cases sgm, rpc-project, rpc-localize, synth,
//                          and GDAL raster I/O for `remap` on non-chip files;
//   * libtessera-opencv.so holds `bench remap --impl opencv` (cv::remap).
// Both live in <dir of the executable>/TESSERA_PLUGIN_RELDIR (../lib/tessera
// in the build tree and after `cmake --install`; apps/CMakeLists.txt puts
// them there), found through /proc/self/exe. A library that cannot be loaded
// is a tessera::Error naming the path and dlerror()'s reason.
//
// `tessera --help` lists every command without loading anything: the GDAL
// library's commands are known here by name and description (kGdalCommands)
// and registered as placeholders; main() loads the library and registers the
// real commands instead when the command line names one of them (so
// `tessera convert --help` shows convert's own options). tests/raster/
// cli_test.cpp checks that the library registers exactly kGdalCommands (with
// the same descriptions) and kGdalBenchKernels.
//
// The entry points are extern "C" functions with C++ signatures, declared
// here once so that the libraries' definitions and the loader's dlsym types
// cannot drift apart. Both sides are built by the same compiler from the
// same tree.
#pragma once

#include <CLI/CLI.hpp>

#include <array>
#include <filesystem>
#include <memory>
#include <string>

#include "bench.hpp"
#include "raster_flags.hpp"
#include "tessera/core/chip_file.hpp"
#include "tessera/core/raster_source.hpp"

namespace tessera::app {

struct PluginCommand {
  const char* name;
  const char* description;
};

// The top-level commands libtessera-gdal.so registers, as --help lists them.
inline constexpr std::array<PluginCommand, 22> kGdalCommands{{
    {"convert", "Convert a raster (GDAL formats, chips) to a chip or a GeoTIFF"},
    {"quicklook", "Write an 8-bit PNG preview of a raster band (+ a JSON legend)"},
    {"match", "Dense stereo matching of a rectified pair (float32 disparity, NaN invalid)"},
    {"rpc", "RPC camera tools: project, localize, triangulate, angles"},
    {"pairs", "Select the stereo pairs of an AOI (viewing angles, time difference)"},
    {"adjust", "Bundle adjustment of the images' RPC biases from tie points (Ceres)"},
    {"toa", "Top-of-atmosphere reflectance of a WorldView-2/3 image (from its .IMD)"},
    {"keypoints", "SIFT keypoints of an image window by window, for every pair it is in"},
    {"chips", "Cut AOI chips from full scenes (windowed reads, RPC moved to the chip)"},
    {"rectify", "Stereo-rectify a pair of images with RPCs (tile-to-chip)"},
    {"synth", "Write a synthetic AOI (images, RPCs, IMD, KML, LiDAR, truth, config)"},
    {"dsm", "Pairwise DSM of a rectified pair: triangulate the disparities, rasterize on UTM"},
    {"fuse", "Median fusion of DSMs (per cell), with count and NMAD rasters"},
    {"align", "Align a LiDAR DSM to a fused DSM (dx, dy, dz) and resample it onto its grid"},
    {"truth", "Ground-truth disparities of a rectified pair from an aligned LiDAR DSM"},
    {"masks", "Building masks of an aligned LiDAR DSM in every view of a rectified pair"},
    {"export", "Write the benchmark dataset from rectified pairs and their ground truth"},
    {"eval", "Score matchers and submissions on a benchmark dataset (bad-1, bad-2, density, MAE)"},
    {"lidar", "Rasterize a LAS point cloud: the highest point per cell of a UTM grid"},
    {"plan", "Run the stages up to pairs, then write the job list for job arrays"},
    {"run", "The whole pipeline on one AOI configuration (resumable)"},
    {"demo", "The main job on a synthetic AOI: render, run the pipeline, report"},
}};
// The bench kernels libtessera-gdal.so registers (sorted), for `bench --help`;
// `tessera bench K` loads the library for any K the executable lacks.
inline constexpr std::array<const char*, 6> kGdalBenchKernels{{"dsm", "raycast", "rpc-localize", "rpc-project", "sgm", "synth"}};

using BenchRegistrar = void (*)(BenchCase);

// Path of libtessera-<name>.so beside the executable (see the header comment).
std::filesystem::path plugin_path(const std::string& name);

// The GDAL library's entry points, resolved on first call (throws
// tessera::Error when the library cannot be loaded).
struct GdalLibrary {
  // Registers the GDAL commands on app (before parsing).
  void (*register_commands)(CLI::App& app);
  // Registers the GDAL bench cases through registrar.
  void (*register_bench_cases)(BenchRegistrar registrar);
  // raster::open_raster: a chip file or anything GDAL reads.
  std::unique_ptr<RasterSource> (*open_raster)(const std::string& path);
  // Throws InputError when the flags do not make valid GeoTIFF options.
  void (*check_tiff)(const TiffFlags& flags);
  // Exports a chip to a GeoTIFF (raster::export_geotiff, the chip's metadata
  // merged under `metadata`); returns the summary line.
  std::string (*export_tiff)(const ChipFile& chip, const std::string& out, const TiffFlags& flags, int threads,
                             const Metadata& metadata);
  // apply_gdal_process_settings (commands.hpp) for a command of the executable
  // that reads or writes through GDAL.
  void (*apply_settings)(const std::string& memory, int threads);
};
const GdalLibrary& gdal_library();

// The OpenCV library's entry points, resolved on first call.
struct OpenCvLibrary {
  // `bench remap --impl opencv`: cv::remap on the benchmark scene, in memory.
  BenchResult (*bench_remap)(const BenchArgs& args);
};
const OpenCvLibrary& opencv_library();

// True when a shared object whose file name starts with "libgdal" is mapped
// in this process (dl_iterate_phdr); the bench line reports it.
bool gdal_loaded();

}  // namespace tessera::app

// The libraries' exported symbols (defined in gdal_plugin.cpp and
// bench_remap_opencv.cpp; looked up by name with dlsym in plugins.cpp).
extern "C" {
void tessera_gdal_register_commands(CLI::App& app);
void tessera_gdal_register_bench_cases(tessera::app::BenchRegistrar registrar);
std::unique_ptr<tessera::RasterSource> tessera_gdal_open_raster(const std::string& path);
void tessera_gdal_check_tiff(const tessera::app::TiffFlags& flags);
void tessera_gdal_apply_settings(const std::string& memory, int threads);
std::string tessera_gdal_export_tiff(const tessera::ChipFile& chip, const std::string& out,
                                     const tessera::app::TiffFlags& flags, int threads,
                                     const tessera::Metadata& metadata);
tessera::app::BenchResult tessera_opencv_bench_remap(const tessera::app::BenchArgs& args);
}
