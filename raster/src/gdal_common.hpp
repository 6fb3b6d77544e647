// Internal to tessera::raster: the pieces every GDAL-facing unit of the
// module shares (gdal_io.cpp, metadata.cpp, crs.cpp). Not installed.
//
// GdalErrorScope silences GDAL's stderr printing on the calling thread for
// its lifetime and gives GDAL's last message, so that failures come back as
// InputErrors in GDAL's own words instead of lines on stderr.
// open_dataset opens a raster read-only, or throws InputError naming the
// file (missing, or not something GDAL reads); the caller owns the handle.
#pragma once

#include <cpl_error.h>
#include <gdal.h>

#include <filesystem>
#include <string>

namespace tessera::raster::detail {

class GdalErrorScope {
 public:
  GdalErrorScope() {
    CPLPushErrorHandler(CPLQuietErrorHandler);
    CPLErrorReset();
  }
  ~GdalErrorScope() { CPLPopErrorHandler(); }
  GdalErrorScope(const GdalErrorScope&) = delete;
  GdalErrorScope& operator=(const GdalErrorScope&) = delete;
  // ": <GDAL's last message>", or "" when GDAL said nothing.
  static std::string last() {
    const char* msg = CPLGetLastErrorMsg();
    return (msg && *msg) ? std::string(": ") + msg : std::string();
  }
  static bool failed() { return CPLGetLastErrorType() >= CE_Failure; }
};

GDALDatasetH open_dataset(const std::filesystem::path& path);

// Line breaks replaced by spaces (chip metadata values are one line each).
std::string one_line(std::string s);

}  // namespace tessera::raster::detail
