# Google Benchmark micro-benchmarks of the kernels (benchmarks/*_bench.cpp).
# End-to-end, side-by-side comparisons run through `tessera bench` and the
# scripts in this folder (bench_*.sh), which also record peak RSS.
find_package(benchmark REQUIRED)

# tessera_add_benchmark(NAME SOURCES ... LIBS ...): a Google Benchmark binary in build/benchmarks/.
function(tessera_add_benchmark name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} benchmark::benchmark)
  target_compile_options(${name} PRIVATE ${TESSERA_WARNINGS})
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/benchmarks)
endfunction()

tessera_add_benchmark(engine_bench SOURCES engine_bench.cpp LIBS tessera::core)
tessera_add_benchmark(sgm_bench SOURCES sgm_bench.cpp LIBS tessera::stereo)

# sgm_golden: prints a hash of sgm_match()'s outputs per case, to diff two
# builds (see the comment at the top of sgm_golden.cpp). Not a test.
add_executable(sgm_golden sgm_golden.cpp)
target_link_libraries(sgm_golden PRIVATE tessera::stereo opencv_core opencv_imgcodecs)
target_compile_options(sgm_golden PRIVATE ${TESSERA_WARNINGS})
target_compile_definitions(sgm_golden PRIVATE
  TESSERA_SGM_GOLDEN_CONES_DIR="${PROJECT_SOURCE_DIR}/tests/data/middlebury-cones")
set_target_properties(sgm_golden PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/benchmarks)

# range_bench: per-tile disparity ranges of a finished run's pairs, source
# against source (widths, time, density, bad-1 and truth outside the
# ranges); see the comment at the top of range_bench.cpp. Not a test.
add_executable(range_bench range_bench.cpp)
target_link_libraries(range_bench PRIVATE tessera::stereo tessera::raster nlohmann_json::nlohmann_json)
target_compile_options(range_bench PRIVATE ${TESSERA_WARNINGS})
set_target_properties(range_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/benchmarks)

# middlebury_eval: matchers side by side on Middlebury pairs (bad-1, bad-2,
# density, MAE, sub-pixel error on common pixels); bench_middlebury.sh runs
# it over the shared data. Not a test.
add_executable(middlebury_eval middlebury_eval.cpp)
target_link_libraries(middlebury_eval PRIVATE tessera::stereo tessera::raster nlohmann_json::nlohmann_json opencv_core
  opencv_imgcodecs)
target_compile_options(middlebury_eval PRIVATE ${TESSERA_WARNINGS})
set_target_properties(middlebury_eval PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/benchmarks)
