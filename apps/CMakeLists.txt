# The `tessera` command: thin subcommands over the libraries. Each module's
# commands live in their own file (apps/<topic>_commands.cpp) and are
# registered in main.cpp.
add_executable(tessera
  main.cpp
  rectify_commands.cpp
  demo_commands.cpp
  bench.cpp
  bench_engine.cpp
  raster_commands.cpp
  bench_raster.cpp
  match_commands.cpp
  bench_sgm.cpp
  rpc_commands.cpp
  bench_geometry.cpp
  bench_synth.cpp
  synth_commands.cpp
)
target_compile_options(tessera PRIVATE ${TESSERA_WARNINGS})
target_compile_definitions(tessera PRIVATE TESSERA_VERSION="${PROJECT_VERSION}")
target_link_libraries(tessera PRIVATE tessera::core CLI11::CLI11 nlohmann_json::nlohmann_json)
target_link_libraries(tessera PRIVATE tessera::raster opencv_core opencv_imgproc)
target_link_libraries(tessera PRIVATE tessera::stereo)
target_link_libraries(tessera PRIVATE tessera::geometry GDAL::GDAL)
install(TARGETS tessera RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
