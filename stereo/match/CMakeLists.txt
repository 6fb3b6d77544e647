# tessera::stereo_match: dense matching of rectified pairs as tile kernels:
# our SGM (sgm.hpp), OpenCV's StereoSGBM (matcher_opencv.hpp), and the
# matcher that streams either with per-tile disparity ranges (matcher.hpp),
# which it can take from a rectification plan. OpenCV is private (StereoSGBM,
# the speckle filter). The SGM row loops are built once per instruction set
# (sgm_portable/avx2/avx512.cpp, target pragmas) and chosen at run time;
# TESSERA_SIMD=PORTABLE makes the automatic choice the portable one.
tessera_add_module(stereo_match SOURCES
  src/sgm.cpp
  src/sgm_portable.cpp
  src/sgm_avx2.cpp
  src/sgm_avx512.cpp
  src/opencv_sgbm.cpp
  src/matcher.cpp
  src/coarse_ranges.cpp
)
target_link_libraries(tessera_stereo_match
  PUBLIC tessera::core tessera::geometry
  PRIVATE tessera::raster tessera::stereo_rectify nlohmann_json::nlohmann_json opencv_core opencv_imgproc opencv_calib3d)
