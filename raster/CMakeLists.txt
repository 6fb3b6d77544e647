# tessera::raster: GDAL import/export, quicklooks, the remap kernel, x/y-map
# averaging and inversion. Depends on core (public API), GDAL and OpenCV
# (image ops, PNG writing) privately: its headers include neither.
tessera_add_module(raster SOURCES
  src/gdal_io.cpp
  src/remap.cpp
  src/xy_map.cpp
  src/quicklook.cpp
)
target_link_libraries(tessera_raster
  PUBLIC tessera::core
  PRIVATE GDAL::GDAL opencv_core opencv_imgproc opencv_imgcodecs TBB::tbb nlohmann_json::nlohmann_json)
# The remap kernel's results must not depend on the instruction set chosen at
# run time: no contraction of a * b + c into FMA on any path.
set_source_files_properties(src/remap.cpp PROPERTIES COMPILE_OPTIONS "-ffp-contract=off;-fopenmp-simd")
if(TESSERA_SIMD STREQUAL "PORTABLE")
  target_compile_definitions(tessera_raster PRIVATE TESSERA_SIMD_PORTABLE=1)
endif()
