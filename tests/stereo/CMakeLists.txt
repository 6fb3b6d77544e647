tessera_add_test(stereo_tests
  SOURCES
    sgm_test.cpp
    sgm_middlebury_test.cpp
    matcher_tile_test.cpp
    matcher_ranges_test.cpp
    matcher_options_test.cpp
    coarse_ranges_test.cpp
  LIBS tessera::stereo opencv_core opencv_imgcodecs)

tessera_add_test(synthetic_aoi_tests
  SOURCES synthetic_aoi_test.cpp
  LIBS tessera::stereo tessera::geometry tessera::raster nlohmann_json::nlohmann_json)

tessera_add_test(rectify_tests
  SOURCES rectify_test.cpp
  LIBS tessera::stereo tessera::geometry tessera::raster GDAL::GDAL)

tessera_add_test(pairwise_dsm_tests
  SOURCES pairwise_dsm_test.cpp dsm_holes_test.cpp fuse_test.cpp las_test.cpp hillshade_test.cpp building_mask_test.cpp align_test.cpp
  LIBS tessera::stereo tessera::geometry tessera::raster nlohmann_json::nlohmann_json)

tessera_add_test(ground_truth_tests
  SOURCES ground_truth_test.cpp disparity_scores_test.cpp
  LIBS tessera::stereo tessera::geometry tessera::raster nlohmann_json::nlohmann_json opencv_core opencv_imgcodecs)

tessera_add_test(prepare_tests
  SOURCES imd_test.cpp pair_selection_test.cpp bundle_adjust_test.cpp toa_test.cpp chips_test.cpp
  LIBS tessera::stereo tessera::geometry tessera::raster nlohmann_json::nlohmann_json GDAL::GDAL)

tessera_add_test(pipeline_tests
  SOURCES pipeline_config_test.cpp
  LIBS tessera::stereo nlohmann_json::nlohmann_json)

# The benchmark's commands chained as a user runs them (needs the tessera command).
if(TARGET tessera)
  add_test(NAME stereo_benchmark_cli COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/benchmark_cli_test.sh $<TARGET_FILE:tessera>)
  add_test(NAME stereo_run_cli COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/run_cli_test.sh $<TARGET_FILE:tessera>)
  add_test(NAME stereo_match_cli COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/match_cli_test.sh $<TARGET_FILE:tessera>
                                         ${TESSERA_TEST_DATA_DIR})
  # mpirun and job arrays (skipped without MPI).
  add_test(NAME stereo_scale_out COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/scale_out_test.sh $<TARGET_FILE:tessera>)
  set_tests_properties(stereo_scale_out PROPERTIES SKIP_RETURN_CODE 77)
endif()
