#include "gdal_init.hpp"

#include <gdal.h>

#include <mutex>

namespace tessera::geometry::detail {

void ensure_gdal_registered() {
  static std::once_flag once;
  std::call_once(once, [] { GDALAllRegister(); });
}

}  // namespace tessera::geometry::detail
