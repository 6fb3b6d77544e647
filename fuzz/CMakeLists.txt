# Fuzz targets (README.md here): one parser each, LLVMFuzzerTestOneInput.
#  * Every build with tests: <target>_fuzz_replay runs the target over its
#    corpus (corpus/<target>/: the seeds and the inputs of earlier findings),
#    a ctest test, so a fixed finding stays fixed.
#  * -DTESSERA_FUZZ=ON (clang): <target>_fuzz, a libFuzzer executable with
#    ASan and UBSan (scripts/fuzz.sh builds and runs them).
set(TESSERA_FUZZ_TARGETS imd rpc_metadata rpc_xml chip_header tile_store aoi_polygon pipeline_config keypoint_grid)
set(fuzz_libs_imd tessera::stereo_prepare)
set(fuzz_libs_rpc_metadata tessera::geometry)
set(fuzz_libs_rpc_xml tessera::geometry)
set(fuzz_libs_chip_header tessera::core)
set(fuzz_libs_tile_store tessera::core)
set(fuzz_libs_aoi_polygon tessera::raster)
set(fuzz_libs_pipeline_config tessera::stereo_pipeline)
set(fuzz_libs_keypoint_grid tessera::geometry)

add_custom_target(fuzz_targets)
foreach(target ${TESSERA_FUZZ_TARGETS})
  if(TESSERA_FUZZ)
    set(exe ${target}_fuzz)
    add_executable(${exe} ${target}_fuzz.cpp)
    target_link_options(${exe} PRIVATE -fsanitize=fuzzer)
  else()
    set(exe ${target}_fuzz_replay)
    add_executable(${exe} ${target}_fuzz.cpp replay_main.cpp)
    add_test(NAME fuzz_replay_${target} COMMAND ${exe} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${target})
  endif()
  target_link_libraries(${exe} PRIVATE ${fuzz_libs_${target}} nlohmann_json::nlohmann_json Eigen3::Eigen)
  target_compile_options(${exe} PRIVATE ${TESSERA_WARNINGS})
  add_dependencies(fuzz_targets ${exe})
endforeach()
