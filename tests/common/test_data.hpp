// Paths of the real files the tests read. They live in the repository's
// tests/data/ (TESSERA_TEST_DATA_DIR, defined by tests/CMakeLists.txt), whose
// README.md gives each file's source, licence and conventions.
//
// test_data("middlebury-cones/left.png") returns the file's path. A missing
// file is a test failure, never a skip: test_data records a GoogleTest
// failure that names the file and points to tests/data/README.md, then
// throws MissingTestData so that the test stops there. The recorded failure
// stands even inside EXPECT_THROW / EXPECT_ANY_THROW or a catch-all.
#pragma once

#include <gtest/gtest.h>

#include <filesystem>
#include <stdexcept>
#include <string>

#ifndef TESSERA_TEST_DATA_DIR
#error "TESSERA_TEST_DATA_DIR must name the tests/data folder (tests/CMakeLists.txt defines it)"
#endif

namespace tessera::testing {

// Thrown by test_data() after it has recorded the test failure.
class MissingTestData : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

inline std::filesystem::path test_data_dir() { return std::filesystem::path(TESSERA_TEST_DATA_DIR); }

// The path of tests/data/<relative>, which must be an existing file.
inline std::filesystem::path test_data(const std::string& relative) {
  const std::filesystem::path p = test_data_dir() / relative;
  if (!std::filesystem::is_regular_file(p)) {
    const std::string message = "test data missing: " + p.string() +
                                " (the repository ships it under tests/data/; see tests/data/README.md)";
    ADD_FAILURE() << message;
    throw MissingTestData(message);
  }
  return p;
}

// The Pleiades pair: pleiades(1) is img_01.tif, pleiades(2) is img_02.tif.
inline std::filesystem::path pleiades(int index) {
  return test_data("pleiades-reunion-pair/img_0" + std::to_string(index) + ".tif");
}

}  // namespace tessera::testing
