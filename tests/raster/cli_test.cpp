// The `tessera` command's split into a lean executable and dlopen'ed
// libraries (apps/plugins.hpp), tested from outside on the built binaries:
//   * --help lists every command, also those of the GDAL library, without it;
//   * --version, bench engine, bench remap (memory and --files) and remap on
//     chip files never map GDAL or OpenCV into the process (LD_DEBUG=files
//     lists every object the loader maps; the bench line's gdal_loaded);
//   * remap on chip files computes the same pixels as raster::remap;
//   * GDAL commands load the library when they run (convert, remap to .tif);
//   * the GDAL library registers exactly the commands and bench kernels the
//     executable announces (kGdalCommands, kGdalBenchKernels), with the
//     same descriptions;
//   * a missing library is a clear error naming its path;
//   * bench sgm runs the SIMD path of --simd and reports it.
#include <dlfcn.h>
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "../common/temp_dir.hpp"
#include "../common/sanitizers.hpp"
#include "las_writer.hpp"
#include "plugins.hpp"
#include <nlohmann/json.hpp>
#include "tessera/core/chip_file.hpp"
#include "tessera/raster/remap.hpp"

namespace {

namespace fs = std::filesystem;
using tessera::testing::TempDir;

const fs::path kTessera = fs::path(TESSERA_BINARY_DIR) / "bin" / "tessera";

struct RunResult {
  int code = -1;
  std::string out, err;
};

std::string slurp(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// Runs `env exe args` in the shell, capturing stdout, stderr and the exit code.
RunResult run(const TempDir& dir, const std::string& args, const std::string& env = "",
        const fs::path& exe = kTessera) {
  const fs::path out = dir / "stdout.txt", err = dir / "stderr.txt";
  const std::string cmd = env + " '" + exe.string() + "' " + args + " >'" + out.string() + "' 2>'" + err.string() + "'";
  const int status = std::system(cmd.c_str());
  RunResult r;
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  r.out = slurp(out);
  r.err = slurp(err);
  return r;
}

bool mentions(const std::string& text, const std::string& what) { return text.find(what) != std::string::npos; }

// A size x size float32 chip with 1 band (a ramp) or 2 bands (a map: a shift
// by (0.25, -0.5), so the output is an interpolated ramp).
void write_chip(const fs::path& path, tessera::i64 size, bool map) {
  tessera::ChipInfo ci;
  ci.width = ci.height = size;
  ci.bands = map ? 2 : 1;
  ci.type = tessera::PixelType::F32;
  auto chip = tessera::ChipFile::create(path, ci);
  for (int b = 0; b < ci.bands; ++b) {
    tessera::Image<float> img(size, size);
    for (tessera::i64 y = 0; y < size; ++y)
      for (tessera::i64 x = 0; x < size; ++x)
        img(x, y) = map ? (b == 0 ? float(x) + 0.25f : float(y) - 0.5f) : float(3 * x + 7 * y);
    chip->write<float>(b, img.cview());
  }
  chip->commit();
}

TEST(Cli, HelpListsEveryCommandWithoutLoadingGdal) {
  TempDir dir("cli");
  const RunResult r = run(dir, "--help", "LD_DEBUG=files");
  ASSERT_EQ(r.code, 0) << r.err;
  for (const char* name : {"bench", "remap"}) EXPECT_TRUE(mentions(r.out, name)) << name << "\n" << r.out;
  for (const auto& c : tessera::app::kGdalCommands) {
    EXPECT_TRUE(mentions(r.out, c.name)) << c.name << "\n" << r.out;
    EXPECT_TRUE(mentions(r.out, c.description)) << c.description << "\n" << r.out;
  }
  EXPECT_FALSE(mentions(r.err, "libgdal")) << "--help loaded GDAL";
}

TEST(Cli, StartUpMapsNeitherGdalNorOpenCv) {
  TempDir dir("cli");
  const RunResult r = run(dir, "--version", "LD_DEBUG=files");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(mentions(r.out, "tessera "));
  ASSERT_TRUE(mentions(r.err, "file=")) << "LD_DEBUG=files printed nothing: cannot check";
  for (const char* lib : {"libgdal", "libopencv", "libtessera-gdal", "libtessera-opencv", "libproj", "libceres"})
    EXPECT_FALSE(mentions(r.err, lib)) << "tessera --version maps " << lib;
}

TEST(Cli, GdalFreeBenchCasesDoNotLoadGdal) {
  TempDir dir("cli");
  for (const std::string& args : {std::string("bench engine --size 200 --tile 64 --threads 1"),
                                  std::string("bench remap --size 200 --tile 64 --threads 1"),
                                  "bench remap --files --size 200 --tile 64 --threads 1 --budget 8M --work-dir '" +
                                      dir.path().string() + "'"}) {
    const RunResult r = run(dir, args, "LD_DEBUG=files");
    ASSERT_EQ(r.code, 0) << args << "\n" << r.err.substr(0, 2000);
    EXPECT_TRUE(mentions(r.out, "\"gdal_loaded\":false")) << args << "\n" << r.out;
    EXPECT_FALSE(mentions(r.err, "libgdal")) << args;
    EXPECT_FALSE(mentions(r.err, "libopencv")) << args;
  }
}

TEST(Cli, BenchRemapOpenCvLoadsOpenCvButNotGdal) {
  TempDir dir("cli");
  const RunResult r = run(dir, "bench remap --impl opencv --size 200 --threads 1", "LD_DEBUG=files");
  ASSERT_EQ(r.code, 0) << r.err.substr(0, 2000);
  EXPECT_TRUE(mentions(r.out, "\"impl\":\"opencv\""));
  EXPECT_TRUE(mentions(r.err, "libopencv_imgproc"));
  EXPECT_FALSE(mentions(r.err, "libgdal"));
}

TEST(Cli, RemapOnChipFilesRunsWithoutGdalAndMatchesTheLibrary) {
  TempDir dir("cli");
  write_chip(dir / "src.chip", 300, false);
  write_chip(dir / "map.chip", 300, true);
  const RunResult r = run(dir,
                    "remap '" + (dir / "src.chip").string() + "' '" + (dir / "map.chip").string() + "' '" +
                        (dir / "out.chip").string() + "' --tile 128 --memory 16M --threads 2",
                    "LD_DEBUG=files");
  ASSERT_EQ(r.code, 0) << r.err.substr(0, 2000);
  EXPECT_FALSE(mentions(r.err, "libgdal"));
  auto src = tessera::ChipFile::open(dir / "src.chip");
  auto map = tessera::ChipFile::open(dir / "map.chip");
  tessera::ImageRaster<float> want(300, 300, 1, 0.0f);
  tessera::raster::remap(*src, *map, want);
  const auto got = tessera::ChipFile::open(dir / "out.chip")->read_image<float>(0, tessera::Rect{0, 0, 300, 300});
  tessera::i64 differing = 0, finite = 0;
  for (tessera::i64 y = 0; y < 300; ++y)
    for (tessera::i64 x = 0; x < 300; ++x) {
      const float a = got(x, y), b = want.band(0)(x, y);
      finite += std::isfinite(a);
      differing += !(a == b || (std::isnan(a) && std::isnan(b)));
    }
  EXPECT_EQ(differing, 0);
  EXPECT_EQ(finite, 299 * 299);  // the last column and the first row map outside
  EXPECT_FLOAT_EQ(got(10, 20), 3 * 10.25f + 7 * 19.5f);
}

TEST(Cli, GdalCommandsLoadTheLibraryWhenTheyRun) {
  TempDir dir("cli");
  write_chip(dir / "src.chip", 64, false);
  write_chip(dir / "map.chip", 64, true);
  RunResult r = run(dir, "convert '" + (dir / "src.chip").string() + "' '" + (dir / "src.tif").string() + "'",
              "LD_DEBUG=files");
  ASSERT_EQ(r.code, 0) << r.err.substr(0, 2000);
  EXPECT_TRUE(mentions(r.err, "libtessera-gdal.so"));
  EXPECT_TRUE(fs::exists(dir / "src.tif"));
  // remap from a GeoTIFF to a GeoTIFF goes through the library.
  r = run(dir, "remap '" + (dir / "src.tif").string() + "' '" + (dir / "map.chip").string() + "' '" +
                   (dir / "out.tif").string() + "' --compression deflate");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(fs::exists(dir / "out.tif"));
  // Bad GeoTIFF flags are refused before the job runs, and leave no file.
  r = run(dir, "remap '" + (dir / "src.chip").string() + "' '" + (dir / "map.chip").string() + "' '" +
                   (dir / "bad.tif").string() + "' --compression jpeg2000");
  EXPECT_EQ(r.code, 1);
  EXPECT_TRUE(mentions(r.err, "jpeg2000")) << r.err;
  EXPECT_FALSE(fs::exists(dir / "bad.tif"));
  // A subcommand's --help comes from the library.
  r = run(dir, "quicklook --help");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(mentions(r.out, "--colormap"));
}

// `tessera bench sgm --simd PATH` times our matcher on the path asked for
// and says which ran; an unknown path is an input error naming the option.
TEST(Cli, BenchSgmRunsTheSimdPathAskedFor) {
  TempDir dir("cli");
  for (const char* path : {"portable", "avx2"}) {
    if (std::string(path) == "avx2" && !__builtin_cpu_supports("avx2")) continue;
    const RunResult r = run(dir, std::string("bench sgm --size 64 --disparities 16 --threads 1 --simd ") + path);
    ASSERT_EQ(r.code, 0) << r.err;
    const nlohmann::json j = nlohmann::json::parse(r.out);
    EXPECT_EQ(j["simd"], path) << r.out;
    // getrusage counts CPU time in scheduler ticks on some kernels: a run
    // this small may read 0, never less.
    EXPECT_GE(j["cpu_seconds"].get<double>(), 0.0) << r.out;
    EXPECT_GE(j["cpu_ns_per_de"].get<double>(), 0.0) << r.out;
    EXPECT_GT(j["mde_per_s"].get<double>(), 0.0) << r.out;
  }
  const RunResult bad = run(dir, "bench sgm --size 64 --disparities 16 --threads 1 --simd sse9");
  EXPECT_EQ(bad.code, 1);
  EXPECT_TRUE(mentions(bad.err, "unknown SIMD path 'sse9'")) << bad.err;
}

TEST(Cli, MissingFilesAreClearErrors) {
  TempDir dir("cli");
  const RunResult r = run(dir, "remap '" + (dir / "nope.chip").string() + "' '" + (dir / "map.chip").string() + "' '" +
                             (dir / "out.chip").string() + "'");
  EXPECT_EQ(r.code, 1);
  EXPECT_TRUE(mentions(r.err, "nope.chip")) << r.err;
  EXPECT_TRUE(mentions(r.err, "does not exist")) << r.err;
}

// Bad input found inside a tile (a corrupt compressed block of the source,
// read by the engine in the middle of the job) keeps its tier: exit code 1,
// a message naming the file and the kernel's tile, and no output file.
TEST(Cli, InputErrorsInsideATileExitWithOne) {
  TempDir dir("cli");
  write_chip(dir / "src.chip", 256, false);
  write_chip(dir / "map.chip", 256, true);
  RunResult r = run(dir, "convert '" + (dir / "src.chip").string() + "' '" + (dir / "src.tif").string() +
                             "' --compression deflate --block 64");
  ASSERT_EQ(r.code, 0) << r.err;
  {
    // Overwrite the middle of the file (compressed tile data) with garbage.
    std::fstream f(dir / "src.tif", std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(static_cast<std::streamoff>(fs::file_size(dir / "src.tif") / 2));
    const std::string junk(4096, '\x5a');
    f.write(junk.data(), static_cast<std::streamsize>(junk.size()));
  }
  r = run(dir, "remap '" + (dir / "src.tif").string() + "' '" + (dir / "map.chip").string() + "' '" +
                   (dir / "out.chip").string() + "'");
  EXPECT_EQ(r.code, 1) << r.err;
  EXPECT_TRUE(mentions(r.err, "src.tif")) << r.err;
  EXPECT_TRUE(mentions(r.err, "kernel 'remap' failed on tile")) << r.err;
  EXPECT_FALSE(mentions(r.err, "internal error")) << r.err;
  EXPECT_FALSE(fs::exists(dir / "out.chip"));
}

// The DSM stage from the command line: a rectify folder and a disparity are
// all it needs (pair.json holds the images' RPCs); the summary is one JSON
// line; a folder without pair.json is an input error that says so.
TEST(Cli, DsmNeedsOnlyTheRectifyFolderAndTheDisparityAndFuses) {
  TempDir dir("cli-dsm");
  const std::string aoi = (dir / "aoi").string(), rect = (dir / "rect").string();
  RunResult r = run(dir, "synth --out '" + aoi + "' --size 256 --images 2 --no-bias --threads 2");
  ASSERT_EQ(r.code, 0) << r.err;
  const nlohmann::json config = nlohmann::json::parse(slurp(dir / "aoi" / "aoi.json"));
  const double h0 = config["height_range_m"][0], h1 = config["height_range_m"][1];
  r = run(dir, "rectify '" + aoi + "/images/synth_01.tif' '" + aoi + "/images/synth_02.tif' --out '" + rect +
                   "' --height-range " + std::to_string(h0) + " " + std::to_string(h1) + " --threads 2");
  ASSERT_EQ(r.code, 0) << r.err;
  r = run(dir, "match '" + rect + "/ref_rect.tif' '" + rect + "/sec_rect.tif' '" + (dir / "disp.tif").string() +
                   "' --ranges '" + rect + "/tiles.json' --range-source rpc --threads 2");
  ASSERT_EQ(r.code, 0) << r.err;
  // The images are moved away: the folder must not need them.
  fs::rename(dir / "aoi" / "images", dir / "aoi" / "moved");
  r = run(dir, "dsm '" + rect + "' '" + (dir / "disp.tif").string() + "' --out '" + (dir / "dsm.tif").string() +
                   "' --counts '" + (dir / "counts.tif").string() + "' --fill-holes 16 --cog --memory 64M --threads 2");
  ASSERT_EQ(r.code, 0) << r.err;
  const nlohmann::json line = nlohmann::json::parse(r.out);
  EXPECT_GT(line["points"].get<long long>(), 10000);
  EXPECT_GT(line["completeness"].get<double>(), 0.3);
  if (!tessera::testing::under_sanitizer()) {
    EXPECT_LE(line["peak_rss_mb"].get<double>(), 64 + 200);
  }
  EXPECT_EQ(line["grid"]["utm_epsg"].get<int>(), config["utm_epsg"].get<int>());
  for (const char* f : {"dsm.tif", "dsm.json", "counts.tif"}) EXPECT_TRUE(fs::exists(dir / f)) << f;
  // --cog: GDAL's own reader sees the COG layout.
  const std::string info = "gdalinfo '" + (dir / "dsm.tif").string() + "' | grep -q 'LAYOUT=COG'";
  EXPECT_EQ(std::system(info.c_str()), 0);
  const nlohmann::json written = nlohmann::json::parse(slurp(dir / "dsm.json"));
  EXPECT_EQ(written["points"], line["points"]);
  // Fusing the DSM with itself keeps its cells, with two heights each.
  r = run(dir, "fuse '" + (dir / "dsm.tif").string() + "' '" + (dir / "dsm.tif").string() + "' --out '" +
                   (dir / "fused.tif").string() + "' --counts '" + (dir / "fused_counts.tif").string() +
                   "' --nmad '" + (dir / "fused_nmad.tif").string() + "' --memory 32M");
  ASSERT_EQ(r.code, 0) << r.err;
  const nlohmann::json fused = nlohmann::json::parse(r.out);
  EXPECT_EQ(fused["inputs"].get<int>(), 2);
  EXPECT_NEAR(fused["completeness"].get<double>(), line["completeness"].get<double>(), 1e-12);
  EXPECT_DOUBLE_EQ(fused["mean_count"].get<double>(), 2.0);
  for (const char* f : {"fused.tif", "fused.json", "fused_counts.tif", "fused_nmad.tif"}) EXPECT_TRUE(fs::exists(dir / f)) << f;

  // A point cloud of the DSM's cell centres 5 m up (LAS 1.2, EPSG code),
  // rasterized onto the DSM's grid and aligned to it: the 5 m come back.
  {
    const nlohmann::json g = line["grid"];
    const std::vector<double> gt = g["geotransform"].get<std::vector<double>>();
    std::vector<tessera::testing::TestPoint> points;
    for (long j = 0; j < g["height"].get<long>(); j += 1)
      for (long i = 0; i < g["width"].get<long>(); i += 1) {
        const double e = gt[0] + (double(i) + 0.5) * gt[1], n = gt[3] + (double(j) + 0.5) * gt[5];
        points.push_back({e, n, 5.0 + 0.001 * double(i + j)});
      }
    tessera::testing::write_las(dir / "lidar.las", points, false, g["utm_epsg"].get<int>(), "");
    r = run(dir, "lidar '" + (dir / "lidar.las").string() + "' --like '" + (dir / "dsm.tif").string() + "' --out '" +
                     (dir / "lidar.tif").string() + "'");
    ASSERT_EQ(r.code, 0) << r.err;
    const nlohmann::json rasterized = nlohmann::json::parse(r.out);
    EXPECT_EQ(rasterized["used"].get<long long>(), static_cast<long long>(points.size()));
    EXPECT_TRUE(fs::exists(dir / "lidar.json"));
    fs::copy_file(dir / "lidar.las", dir / "lidar.laz");
    r = run(dir, "lidar '" + (dir / "lidar.laz").string() + "' --gsd 1 --out '" + (dir / "x.tif").string() + "'");
    EXPECT_EQ(r.code, 1);
    EXPECT_TRUE(mentions(r.err, "Debian ships no LAZ decoder")) << r.err;
    EXPECT_FALSE(fs::exists(dir / "x.tif"));
  }
  fs::create_directories(dir / "empty");
  r = run(dir, "dsm '" + (dir / "empty").string() + "' '" + (dir / "disp.tif").string() + "' --out '" +
                   (dir / "dsm2.tif").string() + "'");
  EXPECT_EQ(r.code, 1);
  EXPECT_TRUE(mentions(r.err, "pair.json: missing or unreadable")) << r.err;
  EXPECT_FALSE(fs::exists(dir / "dsm2.tif"));
}

TEST(Cli, GdalLibraryRegistersWhatTheExecutableAnnounces) {
  const fs::path lib = fs::path(TESSERA_BINARY_DIR) / "bin" / TESSERA_PLUGIN_RELDIR / "libtessera-gdal.so";
  void* handle = dlopen(lib.c_str(), RTLD_NOW | RTLD_LOCAL);
  ASSERT_NE(handle, nullptr) << dlerror();
  auto* commands = reinterpret_cast<decltype(tessera_gdal_register_commands)*>(
      dlsym(handle, "tessera_gdal_register_commands"));
  auto* bench = reinterpret_cast<decltype(tessera_gdal_register_bench_cases)*>(
      dlsym(handle, "tessera_gdal_register_bench_cases"));
  ASSERT_NE(commands, nullptr);
  ASSERT_NE(bench, nullptr);
  CLI::App app;
  commands(app);
  EXPECT_EQ(app.get_subcommands([](CLI::App*) { return true; }).size(), tessera::app::kGdalCommands.size())
      << "update kGdalCommands (apps/plugins.hpp) when the GDAL library gains or loses a command";
  for (const auto& c : tessera::app::kGdalCommands) {
    const CLI::App* sub = app.get_subcommand(c.name);
    EXPECT_EQ(sub->get_description(), c.description) << c.name;
  }
  static std::vector<std::string> kernels;
  kernels.clear();
  bench([](tessera::app::BenchCase c) { kernels.push_back(c.kernel); });
  std::sort(kernels.begin(), kernels.end());
  EXPECT_EQ(kernels, std::vector<std::string>(tessera::app::kGdalBenchKernels.begin(),
                                              tessera::app::kGdalBenchKernels.end()))
      << "update kGdalBenchKernels (apps/plugins.hpp)";
  // Not dlclose'd: the registered callbacks point into the library.
}

TEST(Cli, MissingLibraryIsAClearErrorNamingItsPath) {
  TempDir dir("cli");
  fs::create_directories(dir / "bin");
  fs::copy_file(kTessera, dir / "bin" / "tessera");
  const fs::path exe = dir / "bin" / "tessera";
  RunResult r = run(dir, "--version", "", exe);
  EXPECT_EQ(r.code, 0) << "the executable alone must start";
  r = run(dir, "bench engine --size 64 --threads 1", "", exe);
  EXPECT_EQ(r.code, 0) << r.err;
  r = run(dir, "convert a b", "", exe);
  EXPECT_EQ(r.code, 1);
  const std::string want = (dir / "bin" / TESSERA_PLUGIN_RELDIR / "libtessera-gdal.so").lexically_normal().string();
  EXPECT_TRUE(mentions(r.err, want)) << r.err;
  EXPECT_TRUE(mentions(r.err, "does not exist")) << r.err;
  r = run(dir, "bench sgm --size 64", "", exe);
  EXPECT_EQ(r.code, 1);
  EXPECT_TRUE(mentions(r.err, want)) << r.err;
}

}  // namespace
