tessera_add_test(raster_tests
  SOURCES gdal_io_test.cpp remap_test.cpp xy_map_test.cpp quicklook_test.cpp
  LIBS tessera::raster GDAL::GDAL nlohmann_json::nlohmann_json)
