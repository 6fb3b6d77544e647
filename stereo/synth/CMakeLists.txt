# tessera::stereo_synth: the synthetic AOI writer (synthetic_aoi.hpp):
# images with fitted RPCs, metadata, LiDAR and exact truth, laid out like the
# pipeline's real inputs.
tessera_add_module(stereo_synth SOURCES
  src/synthetic_aoi.cpp
)
target_link_libraries(tessera_stereo_synth
  PUBLIC tessera::core tessera::geometry
  PRIVATE tessera::raster tessera::stereo_rectify tessera::stereo_prepare nlohmann_json::nlohmann_json)
