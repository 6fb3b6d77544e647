# tessera::stereo_pipeline: `tessera run`, the whole pipeline from one AOI
# configuration (pipeline_config.hpp), resumable from per-stage manifests
# (pipeline.hpp; src/stage_manifest.hpp).
tessera_add_module(stereo_pipeline SOURCES
  src/pipeline_config.cpp
  src/stage_manifest.cpp
  src/report_html.cpp
  src/pipeline.cpp
)
target_link_libraries(tessera_stereo_pipeline
  PUBLIC tessera::core tessera::stereo_prepare tessera::stereo_rectify tessera::stereo_match tessera::stereo_dsm
         tessera::stereo_truth nlohmann_json::nlohmann_json
  PRIVATE tessera::raster tessera::geometry tessera::stereo_eval tessera::stereo_dataset)
