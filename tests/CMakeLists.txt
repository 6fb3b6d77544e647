# GoogleTest suite: one *_test.cpp per unit, one executable per module
# (tests/<module>/), registered with ctest through gtest_discover_tests so
# that `ctest -j2` spreads test cases over both cores.
find_package(GTest REQUIRED)
include(GoogleTest)

# Where the shared third-party data lives (../shared/data from the project
# root); tests that need it fail with a clear message when it is missing.
set(TESSERA_SHARED_DATA_DIR "${CMAKE_SOURCE_DIR}/../shared/data" CACHE PATH "Shared real test data")

# tessera_add_test(NAME SOURCES ... LIBS ...)
function(tessera_add_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gtest_main)
  target_compile_options(${name} PRIVATE ${TESSERA_WARNINGS})
  target_compile_definitions(${name} PRIVATE
    TESSERA_SHARED_DATA_DIR="${TESSERA_SHARED_DATA_DIR}"
    TESSERA_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
    TESSERA_BINARY_DIR="${CMAKE_BINARY_DIR}")
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900)
endfunction()

set(_modules core raster geometry stereo)
if(TESSERA_CORE_ONLY)
  set(_modules core)
endif()
foreach(_module IN LISTS _modules)
  add_subdirectory(${_module})
endforeach()

# find_package(Tessera) from an outside project against the install tree.
add_test(NAME install_consumer
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/install_consumer/run.sh ${CMAKE_BINARY_DIR}
                 ${CMAKE_CURRENT_SOURCE_DIR}/install_consumer)
set_tests_properties(install_consumer PROPERTIES TIMEOUT 600)
