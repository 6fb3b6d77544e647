# tessera::geometry: RPC cameras, affine approximation and epipolar geometry,
# feature matching, triangulation, the bundle adjustment of RPC biases, the
# analytic WGS84/UTM, ray casting onto DSMs, viewing angles, the synthetic
# scene and cameras.
# Depends on core and Eigen (public headers), raster (PRIVATE: RPC metadata,
# DSM rasters and CRS descriptions come from its GDAL-facing API), OpenCV and
# Ceres (PRIVATE); never on GDAL directly, never on stereo.
tessera_add_module(geometry SOURCES
  src/affine.cpp
  src/bias_adjustment.cpp
  src/crs.cpp
  src/dsm_grid.cpp
  src/features.cpp
  src/keypoint_grid.cpp
  src/fundamental.cpp
  src/local_frame.cpp
  src/raycast.cpp
  src/rpc.cpp
  src/triangulation.cpp
  src/viewing.cpp
  src/synth/wgs84.cpp
  src/synth/pushbroom_camera.cpp
  src/synth/scene.cpp
  src/synth/render.cpp
  src/rpc_fit.cpp
)
target_link_libraries(tessera_geometry
  PUBLIC tessera::core Eigen3::Eigen nlohmann_json::nlohmann_json
  PRIVATE tessera::raster opencv_core opencv_features2d opencv_calib3d Ceres::ceres)
# The RPC batch kernels are compiled for several instruction sets; without
# contraction (no fused multiply-add) every clone gives the scalar path's bits.
set_source_files_properties(src/rpc.cpp PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
