#include "gdal_common.hpp"

#include <algorithm>
#include <system_error>

#include "tessera/core/error.hpp"

namespace tessera::raster::detail {

GDALDatasetH open_dataset(const std::filesystem::path& path) {
  GdalErrorScope errors;
  GDALDatasetH ds = GDALOpenEx(path.c_str(), GDAL_OF_RASTER | GDAL_OF_READONLY, nullptr, nullptr, nullptr);
  if (!ds) {
    std::error_code ec;
    if (!std::filesystem::exists(path, ec)) fail_input("raster file '", path.string(), "' does not exist");
    fail_input("cannot open '", path.string(), "' as a raster GDAL can read", GdalErrorScope::last());
  }
  return ds;
}

std::string one_line(std::string s) {
  std::replace(s.begin(), s.end(), '\n', ' ');
  std::replace(s.begin(), s.end(), '\r', ' ');
  return s;
}

}  // namespace tessera::raster::detail
