# tessera::stereo_dataset: the benchmark dataset (dataset.hpp: per pair the
# rectified chips, ground truth both ways as GeoTIFF, PFM and optionally
# KITTI PNG, building masks, maps, meta.json; pairs.json, pairs.csv, README).
tessera_add_module(stereo_dataset SOURCES
  src/dataset.cpp
)
target_link_libraries(tessera_stereo_dataset
  PUBLIC tessera::core nlohmann_json::nlohmann_json
  PRIVATE tessera::raster tessera::geometry tessera::stereo_rectify tessera::stereo_prepare)
