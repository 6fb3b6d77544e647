# The `tessera` command: thin subcommands over the libraries. Each module's
# commands live in their own file (apps/<topic>_commands.cpp) and are
# registered in main.cpp.
add_executable(tessera
  main.cpp
  bench.cpp
  bench_engine.cpp
)
target_compile_options(tessera PRIVATE ${TESSERA_WARNINGS})
target_compile_definitions(tessera PRIVATE TESSERA_VERSION="${PROJECT_VERSION}")
target_link_libraries(tessera PRIVATE tessera::core CLI11::CLI11 nlohmann_json::nlohmann_json)
install(TARGETS tessera RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
