tessera_add_test(geometry_tests
  SOURCES
    affine_test.cpp
    bias_adjustment_test.cpp
    disparity_range_test.cpp
    crs_test.cpp
    features_test.cpp
    keypoint_grid_test.cpp
    fundamental_test.cpp
    local_frame_test.cpp
    raycast_test.cpp
    ray_march_test.cpp
    rpc_test.cpp
    triangulation_test.cpp
    viewing_test.cpp
    synth_wgs84_test.cpp
    synth_pushbroom_camera_test.cpp
    synth_scene_test.cpp
    synth_render_test.cpp
    synth_render_geometry_test.cpp
    rpc_fit_test.cpp
  LIBS tessera::geometry tessera::raster GDAL::GDAL Eigen3::Eigen)

# The `tessera rpc` subcommands end to end (needs the tessera command).
if(TARGET tessera)
  add_test(NAME geometry_rpc_cli
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/rpc_cli_test.sh $<TARGET_FILE:tessera> ${TESSERA_TEST_DATA_DIR})
endif()
