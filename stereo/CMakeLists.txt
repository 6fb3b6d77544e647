# tessera::stereo: the pipeline's stereo steps (rectification, SGM and other
# matchers, the synthetic AOI, ...). Depends on core, raster and geometry
# publicly; OpenCV privately (StereoSGBM reference matcher, speckle filter);
# never on GDAL: rasters, metadata and CRSs go through tessera::raster.
# The SGM row loops are built once per instruction set
# (sgm_portable/avx2/avx512.cpp, target pragmas) and chosen at run time;
# TESSERA_SIMD=PORTABLE makes the automatic choice the portable one.
tessera_add_module(stereo SOURCES
  src/sgm.cpp
  src/sgm_portable.cpp
  src/sgm_avx2.cpp
  src/sgm_avx512.cpp
  src/opencv_sgbm.cpp
  src/matcher.cpp
  src/rectify.cpp
  src/synthetic_aoi.cpp
)
target_link_libraries(tessera_stereo
  PUBLIC tessera::core tessera::raster tessera::geometry nlohmann_json::nlohmann_json
  PRIVATE opencv_core opencv_imgproc opencv_calib3d)
