# tessera::geometry: RPC cameras, affine approximation and epipolar geometry,
# feature matching, triangulation, CRS, ray casting onto DSMs, viewing angles.
# Depends on core, Eigen, GDAL (with PROJ through OGR) and OpenCV; never on
# raster or stereo.
tessera_add_module(geometry SOURCES
  src/affine.cpp
  src/crs.cpp
  src/features.cpp
  src/fundamental.cpp
  src/gdal_init.cpp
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
  PUBLIC tessera::core Eigen3::Eigen
  PRIVATE GDAL::GDAL opencv_core opencv_features2d opencv_calib3d)
# The RPC batch kernels are compiled for several instruction sets; without
# contraction (no fused multiply-add) every clone gives the scalar path's bits.
set_source_files_properties(src/rpc.cpp PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
