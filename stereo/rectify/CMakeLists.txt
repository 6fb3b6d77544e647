# tessera::stereo_rectify: tile-to-chip rectification of an RPC pair
# (plan, stitched x/y maps and inverse maps, resampled chips) and its
# evaluation (rectify.hpp).
tessera_add_module(stereo_rectify SOURCES
  src/rectify.cpp
  src/rectified_pair.cpp
  src/vertical_consistency.cpp
)
target_link_libraries(tessera_stereo_rectify
  PUBLIC tessera::core tessera::raster tessera::geometry nlohmann_json::nlohmann_json
  PRIVATE Eigen3::Eigen)
