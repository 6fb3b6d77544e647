# The `tessera` command, in three binaries and an optional fourth (apps/plugins.hpp says why):
#
#   bin/tessera                       the executable: main, bench (engine,
#       remap), remap on chip files. Links tessera::core,
#       tessera::raster_kernels, CLI11, nlohmann-json only: no GDAL, no
#       OpenCV, so start-up is a few milliseconds and a few MB.
#   lib/tessera/libtessera-gdal.so    every command and bench case that needs
#       GDAL (and with it OpenCV, Ceres, ...), dlopen'ed on first use.
#   lib/tessera/libtessera-opencv.so  cv::remap for `bench remap --impl opencv`.
#   lib/tessera/libtessera-mpi.so     MPI for `mpirun ... tessera run` (when
#       MPI is found; apps/mpi_session.hpp), loaded by the GDAL library.
#
# The libraries sit at TESSERA_PLUGIN_RELDIR from the executable, in the build
# tree as after `cmake --install` (both layouts are bin/ + lib.../tessera/).
# Each topic's commands live in their own file (apps/<topic>_commands.cpp).
file(RELATIVE_PATH TESSERA_PLUGIN_RELDIR ${CMAKE_INSTALL_FULL_BINDIR} ${CMAKE_INSTALL_FULL_LIBDIR}/tessera)
set(TESSERA_PLUGIN_RELDIR ${TESSERA_PLUGIN_RELDIR} PARENT_SCOPE)  # for tests/raster/cli_test.cpp
set(TESSERA_PLUGIN_BUILD_DIR ${CMAKE_RUNTIME_OUTPUT_DIRECTORY}/${TESSERA_PLUGIN_RELDIR})

add_executable(tessera
  main.cpp
  engine_flags.cpp
  plugins.cpp
  bench.cpp
  bench_engine.cpp
  bench_raster.cpp
  raster_commands.cpp
)
target_compile_options(tessera PRIVATE ${TESSERA_WARNINGS})
target_compile_definitions(tessera PRIVATE TESSERA_VERSION="${PROJECT_VERSION}"
                                           TESSERA_PLUGIN_RELDIR="${TESSERA_PLUGIN_RELDIR}")
target_link_libraries(tessera PRIVATE tessera::core tessera::raster_kernels CLI11::CLI11
                                      nlohmann_json::nlohmann_json ${CMAKE_DL_LIBS})
install(TARGETS tessera RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

# A plugin: a MODULE library (dlopen only), every symbol resolved at link
# time (--no-undefined), the static Tessera libraries' symbols kept local
# (--exclude-libs) so that only the tessera_* entry points are exported.
function(tessera_add_plugin name)
  add_library(tessera_plugin_${name} MODULE ${ARGN})
  set_target_properties(tessera_plugin_${name} PROPERTIES
    OUTPUT_NAME tessera-${name} PREFIX lib
    LIBRARY_OUTPUT_DIRECTORY ${TESSERA_PLUGIN_BUILD_DIR})
  target_compile_options(tessera_plugin_${name} PRIVATE ${TESSERA_WARNINGS})
  target_link_options(tessera_plugin_${name} PRIVATE -Wl,--no-undefined -Wl,--exclude-libs,ALL)
  install(TARGETS tessera_plugin_${name} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}/tessera)
  add_dependencies(tessera tessera_plugin_${name})  # building `tessera` builds its libraries
endfunction()

tessera_add_plugin(gdal
  gdal_plugin.cpp
  engine_flags.cpp
  raster_gdal_commands.cpp
  rectify_commands.cpp
  demo_commands.cpp
  match_commands.cpp
  bench_sgm.cpp
  rpc_commands.cpp
  bench_geometry.cpp
  bench_synth.cpp
  synth_commands.cpp
  dsm_commands.cpp
  fuse_commands.cpp
  align_commands.cpp
  truth_commands.cpp
  pairs_commands.cpp
  adjust_commands.cpp
  aoi_arguments.cpp
  toa_commands.cpp
  keypoints_commands.cpp
  chips_commands.cpp
  run_commands.cpp
  masks_commands.cpp
  export_commands.cpp
  eval_commands.cpp
  lidar_commands.cpp
  output_folder.cpp
  bench_dsm.cpp
  mpi_session.cpp
)
target_compile_definitions(tessera_plugin_gdal PRIVATE TESSERA_VERSION="${PROJECT_VERSION}")
target_link_libraries(tessera_plugin_gdal PRIVATE tessera::core tessera::raster tessera::stereo tessera::geometry
                                                  GDAL::GDAL opencv_core CLI11::CLI11 nlohmann_json::nlohmann_json)

# libtessera-mpi.so: MPI for `mpirun ... tessera run` (apps/mpi_session.hpp),
# loaded by the GDAL library only when an MPI launcher started the process.
if(MPI_CXX_FOUND)
  tessera_add_plugin(mpi mpi_plugin.cpp)
  target_link_libraries(tessera_plugin_mpi PRIVATE tessera::core MPI::MPI_CXX)
endif()

tessera_add_plugin(opencv bench_remap_opencv.cpp)
target_link_libraries(tessera_plugin_opencv PRIVATE tessera::core opencv_core opencv_imgproc
                                                    nlohmann_json::nlohmann_json)
