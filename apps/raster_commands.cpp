// tessera remap SRC MAP OUT: SRC resampled through the 2-band x/y MAP,
// streamed in bounded memory (a thin front end over raster::remap).
//
// Built into the executable: when SRC and MAP are chip files and OUT is a
// chip (its name does not end in .tif/.tiff), the job runs without loading
// GDAL. Any other input (anything GDAL reads) or a GeoTIFF output goes
// through libtessera-gdal.so (plugins.hpp), loaded for that run. A GeoTIFF
// is written from a temporary chip next to it, removed afterwards. Every
// output is published atomically. (convert and quicklook are in
// raster_gdal_commands.cpp.)
#include <unistd.h>

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <memory>
#include <system_error>

#include "commands.hpp"
#include "plugins.hpp"
#include "raster_flags.hpp"
#include "tessera/core/chip_file.hpp"
#include "tessera/core/error.hpp"
#include "tessera/raster/remap.hpp"

namespace tessera::app {

namespace fs = std::filesystem;

namespace {

// True when the file starts with the chip magic (as raster::is_chip_file,
// which lives with the GDAL I/O).
bool starts_with_chip_magic(const fs::path& path) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) return false;
  char magic[8] = {};
  const std::size_t n = std::fread(magic, 1, sizeof magic, f);
  std::fclose(f);
  return n == sizeof magic && std::memcmp(magic, "TESSCHIP", 8) == 0;
}

// A chip file without GDAL, anything else through the GDAL library.
std::unique_ptr<RasterSource> open_input(const fs::path& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) fail_input("raster file '", path.string(), "' does not exist");
  if (starts_with_chip_magic(path)) return ChipFile::open(path);
  return gdal_library().open_raster(path.string());
}

}  // namespace

void register_raster_commands(CLI::App& app) {
  auto* cmd = app.add_subcommand("remap", "Resample SRC through a 2-band x/y MAP (streamed, bounded memory)");
  auto src_path = std::make_shared<std::string>(), map_path = std::make_shared<std::string>(),
       out_path = std::make_shared<std::string>();
  auto interp = std::make_shared<std::string>("bilinear");
  auto opt = std::make_shared<raster::RemapOptions>();
  auto tile = std::make_shared<i64>(500);
  auto engine = std::make_shared<EngineFlags>();
  auto tiff = std::make_shared<TiffFlags>();
  cmd->add_option("SRC", *src_path, "Source raster (chip or GDAL)")->required();
  cmd->add_option("MAP", *map_path, "x/y map: 2 bands (x, y) of the output's size, NaN = invalid")->required();
  cmd->add_option("OUT", *out_path, "Output (float32): .tif/.tiff = GeoTIFF, else chip file")
      ->required()
      ->check(non_empty_path());
  cmd->add_option("--interp", *interp, "bilinear or bicubic")->capture_default_str();
  cmd->add_option("--cubic-a", opt->cubic_a, "Keys' bicubic parameter, in [-1, 0)")->capture_default_str();
  cmd->add_option("--tile", *tile, "Output tile side in pixels")->check(tile_side())->capture_default_str();
  add_tiff_flags(*cmd, *tiff);
  add_engine_flags(*cmd, *engine);
  cmd->callback([=] {
    check_outputs({*src_path, *map_path}, {*out_path});
    opt->interpolation = raster::parse_interpolation(*interp);
    const bool to_tiff = is_geotiff_name(*out_path);
    const bool uses_gdal = to_tiff || !starts_with_chip_magic(*src_path) || !starts_with_chip_magic(*map_path);
    if (uses_gdal) gdal_library().apply_settings(engine->memory, engine->threads);
    opt->stream = engine->stream(uses_gdal);
    opt->stream.tile_width = opt->stream.tile_height = *tile;
    if (to_tiff) gdal_library().check_tiff(*tiff);  // before any pixel moves
    const auto src = open_input(*src_path);
    const auto map = open_input(*map_path);
    const RasterInfo mi = map->info();
    ChipInfo ci;
    ci.width = mi.width;
    ci.height = mi.height;
    ci.bands = src->info().bands;
    ci.type = PixelType::F32;
    ci.block_width = ci.block_height = tiff->chip_block;
    ci.metadata = {{"remap.source", fs::path(*src_path).filename().string()},
                   {"remap.map", fs::path(*map_path).filename().string()},
                   {"remap.interpolation", raster::interpolation_name(opt->interpolation)}};
    const fs::path chip_path =
        to_tiff ? fs::path(*out_path + ".remap-" + std::to_string(::getpid()) + ".chip") : fs::path(*out_path);
    struct Cleanup {
      fs::path p;
      ~Cleanup() {
        std::error_code ec;
        if (!p.empty()) fs::remove(p, ec);
      }
    } cleanup{to_tiff ? chip_path : fs::path()};
    auto out = ChipFile::create(chip_path, ci);
    const raster::RemapSummary s = raster::remap(*src, *map, *out, *opt);
    out->commit();
    std::cout << s.brief() << "\n";
    if (to_tiff) std::cout << gdal_library().export_tiff(*out, *out_path, *tiff, engine->threads, ci.metadata) << "\n";
  });
}

}  // namespace tessera::app
