# tessera_add_module(NAME [NO_HEADERS] SOURCES ...): a static (or shared,
# with BUILD_SHARED_LIBS) library tessera_<NAME>, alias tessera::<NAME>,
# headers in the calling folder's include/, installed with its own export set
# TesseraTargets-<NAME> so that an outside project can load one module
# without the others' deps. NO_HEADERS: a second target of the same folder
# (sharing its include/), whose headers the first call already installs.
function(tessera_add_module name)
  cmake_parse_arguments(ARG "NO_HEADERS" "" "SOURCES" ${ARGN})
  add_library(tessera_${name} ${ARG_SOURCES})
  add_library(tessera::${name} ALIAS tessera_${name})
  set_target_properties(tessera_${name} PROPERTIES EXPORT_NAME ${name} OUTPUT_NAME tessera_${name})
  target_include_directories(tessera_${name} PUBLIC
    $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_compile_features(tessera_${name} PUBLIC cxx_std_20)
  target_compile_options(tessera_${name} PRIVATE ${TESSERA_WARNINGS})
  install(TARGETS tessera_${name} EXPORT TesseraTargets-${name}
          ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
          LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
  if(NOT ARG_NO_HEADERS)
    install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
  endif()
  install(EXPORT TesseraTargets-${name} NAMESPACE tessera::
          DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/Tessera)
endfunction()
