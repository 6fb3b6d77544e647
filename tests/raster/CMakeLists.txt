tessera_add_test(raster_tests
  SOURCES gdal_io_test.cpp metadata_test.cpp crs_test.cpp remap_test.cpp xy_map_test.cpp quicklook_test.cpp morphology_test.cpp downsample_test.cpp
  LIBS tessera::raster GDAL::GDAL nlohmann_json::nlohmann_json)
target_include_directories(raster_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/../common)

# The `tessera` command's executable/library split (apps/plugins.hpp), run
# from outside on the built binaries.
tessera_add_test(cli_tests
  SOURCES cli_test.cpp
  LIBS tessera::raster_kernels CLI11::CLI11 nlohmann_json::nlohmann_json ${CMAKE_DL_LIBS})
target_include_directories(cli_tests PRIVATE ${CMAKE_SOURCE_DIR}/apps)
target_compile_definitions(cli_tests PRIVATE TESSERA_PLUGIN_RELDIR="${TESSERA_PLUGIN_RELDIR}")
add_dependencies(cli_tests tessera)
