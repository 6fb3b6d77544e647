// tessera convert / quicklook / remap: thin front ends over tessera::raster.
//
//   tessera convert IN OUT        any GDAL raster or chip -> chip (OUT not
//                                 .tif/.tiff) or tiled/COG GeoTIFF
//   tessera quicklook IN OUT.png  8-bit PNG preview (+ OUT.png.json legend)
//   tessera remap SRC MAP OUT     SRC resampled through the 2-band x/y MAP
//
// Inputs may be chip files or anything GDAL reads; outputs ending in .tif or
// .tiff are GeoTIFFs, anything else a chip file. Every output is published
// atomically.
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <iostream>
#include <memory>
#include <system_error>

#include "commands.hpp"
#include "tessera/core/chip_file.hpp"
#include "tessera/core/error.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "tessera/raster/quicklook.hpp"
#include "tessera/raster/remap.hpp"

namespace tessera::app {

namespace fs = std::filesystem;

namespace {

bool is_geotiff_name(const fs::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  return ext == ".tif" || ext == ".tiff";
}

struct TiffFlags {
  std::string compression = "zstd";
  bool cog = false;
  bool predictor = false;
  i64 block = 256;
  i64 chip_block = 500;
};

void add_tiff_flags(CLI::App& cmd, TiffFlags& f) {
  cmd.add_option("--compression", f.compression, "GeoTIFF compression: zstd, deflate, lzw, none")
      ->capture_default_str();
  cmd.add_flag("--cog", f.cog, "Write a Cloud Optimized GeoTIFF (with overviews)");
  cmd.add_flag("--predictor", f.predictor, "Use the horizontal/floating-point predictor");
  cmd.add_option("--block", f.block, "Tile size of a GeoTIFF output (multiple of 16)")->capture_default_str();
  cmd.add_option("--chip-block", f.chip_block, "Block size of a chip output")->capture_default_str();
}

raster::GeoTiffOptions tiff_options(const TiffFlags& f, const EngineFlags& engine) {
  raster::GeoTiffOptions o;
  o.compression = raster::parse_compression(f.compression);
  o.cog = f.cog;
  o.predictor = f.predictor;
  o.block_size = f.block;
  o.threads = engine.threads > 0 ? engine.threads : 1;
  return o;
}

}  // namespace

void register_raster_commands(CLI::App& app) {
  // --- convert ---------------------------------------------------------------
  {
    auto* cmd = app.add_subcommand("convert", "Convert a raster (GDAL formats, chips) to a chip or a GeoTIFF");
    auto in = std::make_shared<std::string>(), out = std::make_shared<std::string>();
    auto engine = std::make_shared<EngineFlags>();
    auto tiff = std::make_shared<TiffFlags>();
    cmd->add_option("IN", *in, "Input raster (anything GDAL reads, or a chip file)")->required();
    cmd->add_option("OUT", *out, "Output: .tif/.tiff = GeoTIFF, anything else = chip file")->required();
    add_tiff_flags(*cmd, *tiff);
    add_engine_flags(*cmd, *engine);
    cmd->callback([in, out, engine, tiff] {
      const auto src = raster::open_raster(*in);
      if (is_geotiff_name(*out)) {
        raster::GeoTiffOptions o = tiff_options(*tiff, *engine);
        o.metadata = raster::metadata_of(*src);
        std::cout << raster::export_geotiff(*src, *out, o).brief() << "\n";
      } else {
        raster::ImportOptions o;
        o.block_width = o.block_height = tiff->chip_block;
        o.buffer_bytes = std::clamp<std::int64_t>(engine->memory_bytes() / 4, o.block_width * o.block_height * 8,
                                                  256LL << 20);
        std::cout << raster::copy_to_chip(*src, *out, raster::metadata_of(*src), o).brief() << "\n";
      }
    });
  }

  // --- quicklook ---------------------------------------------------------------
  {
    auto* cmd = app.add_subcommand("quicklook", "Write an 8-bit PNG preview of a raster band (+ a JSON legend)");
    auto in = std::make_shared<std::string>(), out = std::make_shared<std::string>();
    auto colormap = std::make_shared<std::string>("gray");
    auto opt = std::make_shared<raster::QuicklookOptions>();
    auto percentiles = std::make_shared<std::vector<double>>();
    auto range = std::make_shared<std::vector<double>>();
    auto no_legend = std::make_shared<bool>(false);
    auto engine = std::make_shared<EngineFlags>();
    cmd->add_option("IN", *in, "Input raster (anything GDAL reads, or a chip file)")->required();
    cmd->add_option("OUT", *out, "Output PNG")->required();
    cmd->add_option("--colormap", *colormap, "gray, viridis, turbo, jet, magma, inferno, plasma")
        ->capture_default_str();
    cmd->add_option("--band", opt->band, "Band (0-based)")->capture_default_str();
    cmd->add_option("--percentiles", *percentiles, "Stretch percentiles LOW HIGH (default 2 98)")->expected(2);
    cmd->add_option("--range", *range, "Fixed stretch range LOW HIGH instead of percentiles")->expected(2);
    cmd->add_option("--max-size", opt->max_size, "Longer side of the preview (larger rasters are box-averaged)")
        ->capture_default_str();
    cmd->add_flag("--no-legend", *no_legend, "Do not write the OUT.json legend");
    add_engine_flags(*cmd, *engine);
    cmd->callback([=] {
      opt->colormap = raster::parse_colormap(*colormap);
      if (!percentiles->empty()) opt->low_percentile = (*percentiles)[0], opt->high_percentile = (*percentiles)[1];
      if (!range->empty()) opt->low_value = (*range)[0], opt->high_value = (*range)[1];
      opt->write_legend = !*no_legend;
      const auto src = raster::open_raster(*in);
      std::cout << raster::write_quicklook(*src, *out, *opt).brief() << "\n";
    });
  }

  // --- remap -------------------------------------------------------------------
  {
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
    cmd->add_option("OUT", *out_path, "Output (float32): .tif/.tiff = GeoTIFF, else chip file")->required();
    cmd->add_option("--interp", *interp, "bilinear or bicubic")->capture_default_str();
    cmd->add_option("--cubic-a", opt->cubic_a, "Keys' bicubic parameter, in [-1, 0)")->capture_default_str();
    cmd->add_option("--tile", *tile, "Output tile side in pixels")->capture_default_str();
    add_tiff_flags(*cmd, *tiff);
    add_engine_flags(*cmd, *engine);
    cmd->callback([=] {
      opt->interpolation = raster::parse_interpolation(*interp);
      opt->stream.tile_width = opt->stream.tile_height = *tile;
      opt->stream.threads = engine->threads;
      opt->stream.memory_budget = engine->memory_bytes();
      const auto src = raster::open_raster(*src_path);
      const auto map = raster::open_raster(*map_path);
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
      const bool to_tiff = is_geotiff_name(*out_path);
      // A GeoTIFF is written from a temporary chip next to it, removed afterwards.
      const fs::path chip_path = to_tiff ? fs::path(*out_path + ".remap-" + std::to_string(::getpid()) + ".chip")
                                         : fs::path(*out_path);
      auto out = ChipFile::create(chip_path, ci);
      const raster::RemapSummary s = raster::remap(*src, *map, *out, *opt);
      out->commit();
      std::cout << s.brief() << "\n";
      if (to_tiff) {
        struct Cleanup {
          fs::path p;
          ~Cleanup() {
            std::error_code ec;
            fs::remove(p, ec);
          }
        } cleanup{chip_path};
        raster::GeoTiffOptions o = tiff_options(*tiff, *engine);
        o.metadata = ci.metadata;
        std::cout << raster::export_geotiff(*out, *out_path, o).brief() << "\n";
      }
    });
  }
}

}  // namespace tessera::app
