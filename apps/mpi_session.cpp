// Loading libtessera-mpi.so when an MPI launcher started this process
// (apps/mpi_session.hpp).
#include "mpi_session.hpp"

#include <dlfcn.h>

#include <cstdlib>
#include <filesystem>
#include <string>

#include "tessera/core/error.hpp"

namespace tessera::app {

namespace fs = std::filesystem;

namespace {

// The launcher's variable that says so, or null.
const char* launcher_variable() {
  for (const char* name : {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_SIZE"})
    if (std::getenv(name)) return name;
  return nullptr;
}

}  // namespace

std::unique_ptr<MpiSession> start_mpi_if_launched() {
  const char* variable = launcher_variable();
  if (!variable) return nullptr;
  // The MPI library sits beside the library holding this function.
  Dl_info self{};
  if (dladdr(reinterpret_cast<void*>(&start_mpi_if_launched), &self) == 0 || !self.dli_fname)
    throw Error("tessera: cannot find its own library (dladdr) to load the MPI library beside it");
  const fs::path path = fs::path(self.dli_fname).parent_path() / "libtessera-mpi.so";
  std::error_code ec;
  if (!fs::exists(path, ec))
    throw Error(std::string("tessera run was started by an MPI launcher (") + variable + "=" + std::getenv(variable) +
                "), but this tessera was built without MPI (" + path.string() +
                " does not exist; install libopenmpi-dev and rebuild with -DTESSERA_WITH_MPI=ON)");
  // RTLD_GLOBAL: MPI's own components, which it loads itself, resolve
  // symbols of the MPI libraries this one brings in.
  void* handle = dlopen(path.c_str(), RTLD_NOW | RTLD_GLOBAL);
  if (!handle) {
    const char* reason = dlerror();
    throw Error("tessera: cannot load its MPI library " + path.string() + ": " + (reason ? reason : "unknown dlopen error"));
  }
  auto* start = reinterpret_cast<decltype(tessera_mpi_start)*>(dlsym(handle, "tessera_mpi_start"));
  if (!start) throw Error("tessera: " + path.string() + " has no entry point tessera_mpi_start: a stale build?");
  return std::unique_ptr<MpiSession>(start());
}

}  // namespace tessera::app
