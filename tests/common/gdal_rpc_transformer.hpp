// GDAL's own RPC transformer on an image's RPC, the reference the RPC
// code is checked against (GDAL's pixel/line convention: (0, 0) is the
// top-left pixel's corner, rpc.hpp's x = pixel - 0.5).
#pragma once

#include <cpl_string.h>
#include <gdal.h>
#include <gdal_alg.h>

#include <filesystem>
#include <stdexcept>
#include <string>

namespace tessera::testing {

struct GdalRpcTransformer {
  void* handle = nullptr;
  explicit GdalRpcTransformer(const std::filesystem::path& image) {
    GDALAllRegister();
    GDALDatasetH ds = GDALOpen(image.c_str(), GA_ReadOnly);
    if (!ds) throw std::runtime_error("GDAL cannot open " + image.string());
    GDALRPCInfoV2 info;
    const bool ok = GDALExtractRPCInfoV2(GDALGetMetadata(ds, "RPC"), &info);
    GDALClose(ds);
    if (!ok) throw std::runtime_error("GDAL finds no RPC in " + image.string());
    char** options = nullptr;
    // GDAL's inverse stops at 0.1 px by default; ask it for full precision.
    options = CSLSetNameValue(options, "RPC_PIXEL_ERROR_THRESHOLD", "1e-9");
    options = CSLSetNameValue(options, "RPC_MAX_ITERATIONS", "200");
    handle = GDALCreateRPCTransformerV2(&info, FALSE, 0.0, options);
    CSLDestroy(options);
    if (!handle) throw std::runtime_error("GDALCreateRPCTransformerV2 failed");
  }
  ~GdalRpcTransformer() { GDALDestroyRPCTransformer(handle); }
  // GDAL pixel/line of a ground point.
  bool project(double lon, double lat, double h, double& pixel, double& line) const {
    int ok = 0;
    pixel = lon, line = lat;
    double z = h;
    GDALRPCTransform(handle, TRUE, 1, &pixel, &line, &z, &ok);
    return ok;
  }
  bool localize(double pixel, double line, double h, double& lon, double& lat) const {
    int ok = 0;
    lon = pixel, lat = line;
    double z = h;
    GDALRPCTransform(handle, FALSE, 1, &lon, &lat, &z, &ok);
    return ok;
  }
};

}  // namespace tessera::testing
