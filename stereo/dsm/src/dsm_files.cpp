#include "tessera/stereo/dsm_files.hpp"

#include <algorithm>

#include "tessera/core/atomic_file.hpp"
#include "tessera/raster/gdal_io.hpp"

namespace tessera::stereo::dsm_files {

namespace fs = std::filesystem;

std::unique_ptr<ChipFile> scratch_chip(const fs::path& out, const std::string& tag, const geometry::DsmGrid& grid,
                                       PixelType type) {
  return scratch_chip(out, tag, grid.width, grid.height, type);
}

std::unique_ptr<ChipFile> scratch_chip(const fs::path& out, const std::string& tag, i64 width, i64 height,
                                       PixelType type) {
  ChipInfo info;
  info.width = width;
  info.height = height;
  info.type = type;
  info.block_width = info.block_height = 256;
  return ChipFile::create_scratch(out, tag, info);
}

void export_on_grid(const ChipFile& chip, const geometry::DsmGrid& grid, const fs::path& path, const Metadata& extra,
                    std::optional<double> nodata, int threads, bool cog) {
  raster::GeoTiffOptions tiff;
  tiff.cog = cog;
  tiff.metadata = grid.metadata();
  tiff.metadata.insert(tiff.metadata.end(), extra.begin(), extra.end());
  tiff.nodata = nodata;
  tiff.threads = std::max(1, threads);
  raster::export_geotiff(chip, path, tiff);
}

void write_summary(const fs::path& out, const nlohmann::json& summary) {
  fs::path json_path = out;
  json_path.replace_extension(".json");
  write_file_atomically(json_path, summary.dump(2) + "\n");
}

}  // namespace tessera::stereo::dsm_files
