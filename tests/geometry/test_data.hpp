// Paths of the shared real data used by the geometry tests. A missing file
// is a test failure with a clear message (never a skip): the tests exist to
// check the geometry on real RPCs.
#pragma once

#include <filesystem>
#include <stdexcept>
#include <string>

namespace tessera::geometry::test {

inline std::filesystem::path shared_data(const std::string& relative) {
  const std::filesystem::path p = std::filesystem::path(TESSERA_SHARED_DATA_DIR) / relative;
  if (!std::filesystem::exists(p))
    throw std::runtime_error("shared test data missing: " + p.string() +
                             " (the geometry tests need ../shared/data/pleiades-reunion-pair; see its README)");
  return p;
}

inline std::filesystem::path pleiades(int index) {
  return shared_data("pleiades-reunion-pair/img_0" + std::to_string(index) + ".tif");
}

// A fresh scratch folder for one test, removed by the caller.
inline std::filesystem::path scratch_dir(const std::string& name) {
  const auto dir = std::filesystem::path(TESSERA_BINARY_DIR) / "test-scratch" / "geometry" / name;
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

}  // namespace tessera::geometry::test
