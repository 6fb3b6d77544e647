// tessera convert / quicklook, and the GDAL raster I/O of tessera remap: the
// raster commands' GDAL side, built into libtessera-gdal.so (plugins.hpp).
//
//   tessera convert IN OUT        any GDAL raster or chip -> chip (OUT not
//                                 .tif/.tiff) or tiled/COG GeoTIFF
//   tessera quicklook IN OUT.png  8-bit PNG preview (+ OUT.png.json legend)
//
// `tessera remap` itself lives in the executable (raster_commands.cpp) and
// runs on chip files without GDAL; for other inputs or a GeoTIFF output it
// calls the tessera_gdal_* entry points at the end of this file.
// Every output is published atomically.
#include <algorithm>
#include <filesystem>
#include <iostream>
#include <memory>

#include "commands.hpp"
#include "plugins.hpp"
#include "raster_flags.hpp"
#include "tessera/core/chip_file.hpp"
#include "tessera/core/error.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "tessera/raster/quicklook.hpp"

namespace tessera::app {

namespace {

raster::GeoTiffOptions tiff_options(const TiffFlags& f, int threads) {
  raster::GeoTiffOptions o;
  o.compression = raster::parse_compression(f.compression);
  o.cog = f.cog;
  if (f.predictor) o.predictor = *f.predictor;
  if (f.level) {
    const int top = raster::max_compression_level(o.compression);
    if (*f.level < 0 || *f.level > top)
      fail_input("--level ", *f.level, ": --compression ", f.compression, " takes ",
                 top == 0 ? std::string("no level (0 only)") : "0 (GDAL's default) to " + std::to_string(top));
    o.compression_level = *f.level;
  }
  if (f.block < 16 || f.block > 4096 || f.block % 16 != 0)
    fail_input("--block ", f.block, ": a multiple of 16 from 16 to 4096");
  o.block_size = f.block;
  o.threads = threads > 0 ? threads : 1;
  o.validate();
  return o;
}

}  // namespace

void register_raster_gdal_commands(CLI::App& app) {
  // --- convert ---------------------------------------------------------------
  {
    auto* cmd = app.add_subcommand("convert", "Convert a raster (GDAL formats, chips) to a chip or a GeoTIFF");
    auto in = std::make_shared<std::string>(), out = std::make_shared<std::string>();
    auto engine = std::make_shared<EngineFlags>();
    auto tiff = std::make_shared<TiffFlags>();
    cmd->add_option("IN", *in, "Input raster (anything GDAL reads, or a chip file)")->required();
    cmd->add_option("OUT", *out, "Output: .tif/.tiff = GeoTIFF, anything else = chip file")
        ->required()
        ->check(non_empty_path());
    add_tiff_flags(*cmd, *tiff);
    add_engine_flags(*cmd, *engine);
    cmd->callback([in, out, engine, tiff] {
      check_outputs({*in}, {*out});
      apply_gdal_process_settings(*engine);
      const auto src = raster::open_raster(*in);
      if (is_geotiff_name(*out)) {
        raster::GeoTiffOptions o = tiff_options(*tiff, engine->threads);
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
    cmd->add_option("OUT", *out, "Output PNG")->required()->check(non_empty_path());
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
      check_outputs({*in}, {*out, *no_legend ? std::string() : *out + ".json"});
      apply_gdal_process_settings(*engine);
      opt->colormap = raster::parse_colormap(*colormap);
      if (!percentiles->empty()) opt->low_percentile = (*percentiles)[0], opt->high_percentile = (*percentiles)[1];
      if (!range->empty()) opt->low_value = (*range)[0], opt->high_value = (*range)[1];
      opt->write_legend = !*no_legend;
      const auto src = raster::open_raster(*in);
      std::cout << raster::write_quicklook(*src, *out, *opt).brief() << "\n";
    });
  }
}

}  // namespace tessera::app

// --- the GDAL side of `tessera remap` (plugins.hpp) ------------------------------

std::unique_ptr<tessera::RasterSource> tessera_gdal_open_raster(const std::string& path) {
  return tessera::raster::open_raster(path);
}

void tessera_gdal_check_tiff(const tessera::app::TiffFlags& flags) { tessera::app::tiff_options(flags, 1); }

void tessera_gdal_apply_settings(const std::string& memory, int threads) {
  tessera::app::EngineFlags flags;
  flags.memory = memory;
  flags.threads = threads;
  tessera::app::apply_gdal_process_settings(flags);
}

std::string tessera_gdal_export_tiff(const tessera::ChipFile& chip, const std::string& out,
                                     const tessera::app::TiffFlags& flags, int threads,
                                     const tessera::Metadata& metadata) {
  tessera::raster::GeoTiffOptions o = tessera::app::tiff_options(flags, threads);
  o.metadata = metadata;
  return tessera::raster::export_geotiff(chip, out, o).brief();
}
