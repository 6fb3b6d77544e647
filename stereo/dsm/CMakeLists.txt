# tessera::stereo_dsm: disparities to heights (pairwise_dsm.hpp: triangulation
# through the maps and RPCs, rasterized per UTM cell as a gather kernel over
# the DSM grid; dsm_steps.hpp: its steps; dsm_holes.hpp: small-hole filling;
# fuse.hpp: median fusion of many DSMs; align.hpp: LiDAR-to-DSM alignment;
# las.hpp: LAS point clouds rasterized by the highest point per cell;
# hillshade.hpp: relief quicklooks; building_mask.hpp: buildings told from
# ground and trees; dsm_files.hpp: the file-level calls' scratch
# chips, exports and summaries).
tessera_add_module(stereo_dsm SOURCES
  src/pairwise_dsm.cpp
  src/dsm_steps.cpp
  src/dsm_holes.cpp
  src/fuse.cpp
  src/align.cpp
  src/las.cpp
  src/hillshade.cpp
  src/dsm_files.cpp
  src/building_mask.cpp
)
target_link_libraries(tessera_stereo_dsm
  PUBLIC tessera::core tessera::geometry tessera::stereo_rectify nlohmann_json::nlohmann_json
  PRIVATE tessera::raster Eigen3::Eigen)
