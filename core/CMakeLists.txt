# tessera::core: the streaming tile engine. Depends on TBB, Boost.Interprocess
# (header-only) and zstd only: never GDAL, OpenCV or Ceres.
tessera_add_module(core SOURCES
  src/error.cpp
  src/arena.cpp
  src/rect.cpp
  src/pixel_type.cpp
  src/units.cpp
  src/tile_grid.cpp
  src/budget.cpp
  src/kernel.cpp
  src/raster_source.cpp
  src/chip_file.cpp
  src/stream.cpp
  src/reduce.cpp
  src/tile_store.cpp
  src/atomic_file.cpp
  src/file_digest.cpp
  src/timer.cpp
)
target_link_libraries(tessera_core PUBLIC TBB::tbb Boost::boost PRIVATE PkgConfig::ZSTD)
# TESSERA_SIMD=PORTABLE: no run-time SIMD dispatch anywhere (the clone
# macros of simd.hpp expand to nothing; SGM's automatic choice is its
# portable path). PUBLIC, so that every module and every consumer of the
# headers sees the same choice.
if(TESSERA_SIMD STREQUAL "PORTABLE")
  target_compile_definitions(tessera_core PUBLIC TESSERA_SIMD_PORTABLE=1)
endif()
