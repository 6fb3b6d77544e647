# tessera::stereo_truth: the benchmark's truth (ground_truth.hpp: ground-truth
# disparities of a rectified pair from an aligned LiDAR DSM, both directions,
# with the LRRL check).
tessera_add_module(stereo_truth SOURCES
  src/ground_truth.cpp
)
target_link_libraries(tessera_stereo_truth
  PUBLIC tessera::core tessera::geometry tessera::stereo_rectify nlohmann_json::nlohmann_json
  PRIVATE tessera::raster tessera::stereo_dsm Eigen3::Eigen)
