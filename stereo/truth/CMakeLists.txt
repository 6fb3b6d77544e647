# tessera::stereo_truth: the benchmark's truth (ground_truth.hpp: ground-truth
# disparities of a rectified pair from an aligned LiDAR DSM, both directions,
# with the LRRL check; truth_masks.hpp: building masks in every view of the pair,
# along the same rays).
tessera_add_module(stereo_truth SOURCES
  src/ground_truth.cpp
  src/truth_masks.cpp
)
target_link_libraries(tessera_stereo_truth
  PUBLIC tessera::core tessera::geometry tessera::stereo_rectify tessera::stereo_dsm nlohmann_json::nlohmann_json
  PRIVATE tessera::raster Eigen3::Eigen)
