// Loading the optional libraries of the `tessera` command (see plugins.hpp).
#include "plugins.hpp"

#include <dlfcn.h>
#include <link.h>

#include <cstring>
#include <mutex>
#include <system_error>

#include "tessera/core/error.hpp"

namespace tessera::app {

namespace fs = std::filesystem;

fs::path plugin_path(const std::string& name) {
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (ec) throw Error("tessera: cannot find its own executable (/proc/self/exe): " + ec.message());
  return (exe.parent_path() / TESSERA_PLUGIN_RELDIR / ("libtessera-" + name + ".so")).lexically_normal();
}

namespace {

// Loads libtessera-<name>.so once (never unloaded: its code backs registered
// commands until exit) and resolves `symbol` in it.
void* plugin_symbol(const std::string& name, const char* why, const char* symbol) {
  const fs::path path = plugin_path(name);
  // RTLD_LOCAL: the library's own copies of core and CLI11 stay private to it.
  void* handle = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
  if (!handle) {
    const char* reason = dlerror();
    std::error_code ec;
    throw Error("tessera needs its " + std::string(why) + " library " + path.string() + (fs::exists(path, ec) ? "" : ", which does not exist") +
                " (it is built and installed beside the executable, in " TESSERA_PLUGIN_RELDIR "): " +
                (reason ? reason : "unknown dlopen error"));
  }
  void* sym = dlsym(handle, symbol);
  if (!sym) throw Error("tessera: " + path.string() + " has no entry point " + symbol + ": a stale build?");
  return sym;
}

// The entry point's type comes from its declaration in plugins.hpp
// (decltype only: the executable never links against the symbol itself).
template <class Fn>
Fn* resolve(const std::string& name, const char* why, const char* symbol) {
  return reinterpret_cast<Fn*>(plugin_symbol(name, why, symbol));
}

}  // namespace

const GdalLibrary& gdal_library() {
  static std::once_flag once;
  static GdalLibrary lib{};
  std::call_once(once, [] {
    const char* why = "GDAL command";
    GdalLibrary l;
    l.register_commands = resolve<decltype(tessera_gdal_register_commands)>("gdal", why, "tessera_gdal_register_commands");
    l.register_bench_cases =
        resolve<decltype(tessera_gdal_register_bench_cases)>("gdal", why, "tessera_gdal_register_bench_cases");
    l.open_raster = resolve<decltype(tessera_gdal_open_raster)>("gdal", why, "tessera_gdal_open_raster");
    l.check_tiff = resolve<decltype(tessera_gdal_check_tiff)>("gdal", why, "tessera_gdal_check_tiff");
    l.export_tiff = resolve<decltype(tessera_gdal_export_tiff)>("gdal", why, "tessera_gdal_export_tiff");
    l.apply_settings = resolve<decltype(tessera_gdal_apply_settings)>("gdal", why, "tessera_gdal_apply_settings");
    lib = l;
  });
  return lib;
}

const OpenCvLibrary& opencv_library() {
  static std::once_flag once;
  static OpenCvLibrary lib{};
  std::call_once(once, [] {
    lib.bench_remap = resolve<decltype(tessera_opencv_bench_remap)>("opencv", "OpenCV benchmark", "tessera_opencv_bench_remap");
  });
  return lib;
}

bool gdal_loaded() {
  bool found = false;
  dl_iterate_phdr(
      [](dl_phdr_info* info, std::size_t, void* data) {
        const char* name = info->dlpi_name ? std::strrchr(info->dlpi_name, '/') : nullptr;
        name = name ? name + 1 : info->dlpi_name;
        if (name && std::strncmp(name, "libgdal", 7) == 0) *static_cast<bool*>(data) = true;
        return 0;
      },
      &found);
  return found;
}

}  // namespace tessera::app
