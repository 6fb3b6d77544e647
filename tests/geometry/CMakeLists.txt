tessera_add_test(geometry_tests
  SOURCES
    affine_test.cpp
    crs_test.cpp
    features_test.cpp
    local_frame_test.cpp
    raycast_test.cpp
    rpc_test.cpp
    triangulation_test.cpp
    viewing_test.cpp
    synth_wgs84_test.cpp
    synth_pushbroom_camera_test.cpp
    synth_scene_test.cpp
    synth_render_test.cpp
    rpc_fit_test.cpp
  LIBS tessera::geometry GDAL::GDAL Eigen3::Eigen)
