# Tessera: out-of-core tiled raster processing and a satellite stereo pipeline.
#
# One library target per module (tessera::core, tessera::raster,
# tessera::geometry, tessera::stereo); the `tessera` command in apps/ ends up
# at build/bin/tessera. Dependencies are found once here and attached to the
# module that needs them, PUBLIC or PRIVATE, in the module's own CMakeLists.
cmake_minimum_required(VERSION 3.22)
project(Tessera VERSION 0.1.0 LANGUAGES CXX
        DESCRIPTION "Out-of-core tiled raster processing and satellite stereo")

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

option(TESSERA_BUILD_TESTS "Build the GoogleTest suite" ON)
option(TESSERA_BUILD_BENCHMARKS "Build the Google Benchmark micro-benchmarks" ON)
# Core only: the streaming engine alone (TBB, Boost, zstd), for projects that
# embed it without GDAL, OpenCV or Ceres on the machine.
option(TESSERA_CORE_ONLY "Build only tessera::core and its tests" OFF)
# Sanitizers: "address" (ASan + UBSan; ON means the same) or "thread"
# (TSan). scripts/sanitize.sh builds and runs the test suite under them.
set(TESSERA_SANITIZE "OFF" CACHE STRING "Sanitizers: OFF, address (ASan + UBSan) or thread (TSan)")
set_property(CACHE TESSERA_SANITIZE PROPERTY STRINGS OFF address thread)
# libFuzzer targets (fuzz/README.md): clang only; the whole tree is then
# instrumented for coverage and built with ASan and UBSan.
option(TESSERA_FUZZ "Build the libFuzzer targets of fuzz/ (clang)" OFF)
# MPI for `mpirun -np N tessera run` (apps/mpi_session.hpp): a library of its
# own, libtessera-mpi.so, built when MPI is found; OFF drops it (the rest of
# the build is the same either way).
option(TESSERA_WITH_MPI "Build the MPI library of tessera run when MPI is found" ON)
# SIMD dispatch of the hot kernels. AUTO picks AVX2/AVX-512 at run time when
# the CPU has them; PORTABLE forces the plain C++ path everywhere (CI builds
# both and checks that the results are bit-identical).
set(TESSERA_SIMD "AUTO" CACHE STRING "SIMD dispatch: AUTO or PORTABLE")
set_property(CACHE TESSERA_SIMD PROPERTY STRINGS AUTO PORTABLE)

if(TESSERA_SANITIZE MATCHES "^(ON|address)$")
  # -fno-sanitize=vptr: oneTBB's flow graph (graph_task::destruct_and_deallocate,
  # Debian's 2021.8) destroys its tasks through a downcast the vptr check
  # reports on every stream; the rest of UBSan stays on. Failures abort.
  add_compile_options(-fsanitize=address,undefined -fno-sanitize=vptr -fno-sanitize-recover=undefined
                      -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
elseif(TESSERA_SANITIZE STREQUAL "thread")
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer)
  add_link_options(-fsanitize=thread)
elseif(NOT TESSERA_SANITIZE MATCHES "^(OFF|)$")
  message(FATAL_ERROR "TESSERA_SANITIZE is '${TESSERA_SANITIZE}': OFF, address or thread")
endif()

if(TESSERA_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "TESSERA_FUZZ needs clang (libFuzzer): configure with CXX=clang++ (scripts/fuzz.sh does)")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize=vptr -fno-sanitize-recover=undefined
                      -fno-omit-frame-pointer -g)
  add_link_options(-fsanitize=address,undefined)
endif()

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(GNUInstallDirs)
include(TesseraModule)
include(CMakePackageConfigHelpers)

# --- dependencies (all from Debian 12 packages) -----------------------------
find_package(PkgConfig REQUIRED)
find_package(TBB REQUIRED)
find_package(Boost 1.74 REQUIRED)
pkg_check_modules(ZSTD REQUIRED IMPORTED_TARGET libzstd)
if(NOT TESSERA_CORE_ONLY)
  find_package(GDAL REQUIRED)
  find_package(Eigen3 3.3 REQUIRED NO_MODULE)
  find_package(OpenCV REQUIRED COMPONENTS core imgproc features2d calib3d imgcodecs)
  find_package(Ceres REQUIRED)
  find_package(CLI11 REQUIRED)
  find_package(nlohmann_json 3 REQUIRED)
  if(TESSERA_WITH_MPI)
    # MPI's C API from C++ (the project has no C), without the old C++ bindings.
    set(MPI_CXX_SKIP_MPICXX ON)
    find_package(MPI COMPONENTS CXX)
    if(NOT MPI_CXX_FOUND)
      message(STATUS "MPI not found: tessera run works in one process only (libopenmpi-dev adds mpirun)")
    endif()
  endif()
endif()

# Warnings for our own code only.
set(TESSERA_WARNINGS -Wall -Wextra -Wpedantic -Wno-unused-parameter -Wno-missing-field-initializers)

add_subdirectory(core)
if(NOT TESSERA_CORE_ONLY)
  add_subdirectory(raster)
  add_subdirectory(geometry)
  add_subdirectory(stereo)
  add_subdirectory(apps)
endif()

if(TESSERA_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(NOT TESSERA_CORE_ONLY AND (TESSERA_BUILD_TESTS OR TESSERA_FUZZ))
  add_subdirectory(fuzz)
endif()
if(TESSERA_BUILD_BENCHMARKS AND NOT TESSERA_CORE_ONLY)
  add_subdirectory(benchmarks)
endif()

# --- install and export --------------------------------------------------------
# find_package(Tessera) loads tessera::core (needs TBB, Boost, zstd only);
# find_package(Tessera COMPONENTS raster geometry stereo) loads the others.
set(TESSERA_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/Tessera)
configure_package_config_file(cmake/TesseraConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/TesseraConfig.cmake
  INSTALL_DESTINATION ${TESSERA_CMAKE_DIR})
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/TesseraConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/TesseraConfig.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/TesseraConfigVersion.cmake
        DESTINATION ${TESSERA_CMAKE_DIR})
