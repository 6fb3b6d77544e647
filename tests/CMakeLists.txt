# GoogleTest suite: one *_test.cpp per unit, one executable per module
# (tests/<module>/), registered with ctest through gtest_discover_tests so
# that `ctest -j2` spreads test cases over both cores.
find_package(GTest REQUIRED)
include(GoogleTest)

# The real files the tests read, shipped in the repository (tests/data/,
# sources and licences in its README.md). Tests name them through
# tests/common/test_data.hpp, which makes a missing file a test failure.
set(TESSERA_TEST_DATA_DIR "${CMAKE_CURRENT_SOURCE_DIR}/data")

# tessera_add_test(NAME SOURCES ... LIBS ...)
function(tessera_add_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gtest_main)
  target_compile_options(${name} PRIVATE ${TESSERA_WARNINGS})
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_FUNCTION_LIST_DIR}/common)
  target_compile_definitions(${name} PRIVATE
    TESSERA_TEST_DATA_DIR="${TESSERA_TEST_DATA_DIR}"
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
# Not under the sanitizers: the consumer links the installed libraries
# without the sanitizer runtimes they were built for.
if(TESSERA_SANITIZE MATCHES "^(OFF|)$")
  add_test(NAME install_consumer
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/install_consumer/run.sh ${CMAKE_BINARY_DIR}
                   ${CMAKE_CURRENT_SOURCE_DIR}/install_consumer)
  set_tests_properties(install_consumer PROPERTIES TIMEOUT 600)
endif()

# What no command may do to its inputs and outputs (needs the tessera command).
if(TARGET tessera)
  add_test(NAME cli_safety COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli_safety_test.sh $<TARGET_FILE:tessera>)
endif()
# The bad-input table: every reader's spoiled files, every command's
# nonsense options (issue 19).
if(TARGET tessera)
  add_test(NAME bad_input COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/bad_input_test.sh $<TARGET_FILE:tessera>)
  set_tests_properties(bad_input PROPERTIES TIMEOUT 600)
endif()
