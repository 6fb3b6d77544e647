# The raster module is two targets, so that a program can stream the
# resampling kernels without loading GDAL's dependency tree (about 140
# shared libraries, 0.2-0.6 s and 50 MB of start-up for the `tessera`
# command):
#
# tessera::raster_kernels: the GDAL- and OpenCV-free part: the remap kernel,
#   x/y-map averaging and inversion (remap.hpp, xy_map.hpp). Depends on core
#   (public API) and TBB only. The `tessera` executable links this one.
# tessera::raster: everything that talks to GDAL/OGR: import/export
#   (gdal_io.hpp), dataset metadata and .RPB sidecars (metadata.hpp), CRS
#   transforms through OGR/PROJ (crs.hpp); and quicklooks (quicklook.hpp),
#   plus everything of raster_kernels (PUBLIC), so that linking
#   tessera::raster still gives the whole module. GDAL and OpenCV (colour
#   maps, PNG writing) are PRIVATE: its headers include neither.
#
# Both share the headers in raster/include (installed once).
tessera_add_module(raster_kernels SOURCES
  src/remap.cpp
  src/xy_map.cpp
  src/morphology.cpp
  src/downsample.cpp
)
target_link_libraries(tessera_raster_kernels
  PUBLIC tessera::core
  PRIVATE TBB::tbb)
# The remap kernel's results must not depend on the instruction set chosen at
# run time: no contraction of a * b + c into FMA on any path.
set_source_files_properties(src/remap.cpp PROPERTIES COMPILE_OPTIONS "-ffp-contract=off;-fopenmp-simd")

tessera_add_module(raster NO_HEADERS SOURCES
  src/gdal_common.cpp
  src/gdal_io.cpp
  src/metadata.cpp
  src/crs.cpp
  src/quicklook.cpp
  src/png.cpp
  src/aoi_polygon.cpp
)
target_link_libraries(tessera_raster
  PUBLIC tessera::core tessera::raster_kernels
  PRIVATE GDAL::GDAL opencv_core opencv_imgproc opencv_imgcodecs TBB::tbb nlohmann_json::nlohmann_json)
