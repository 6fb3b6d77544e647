// tessera: the command-line front end. Subcommands are registered by topic
// (see commands.hpp); errors from the library come back as exceptions and are
// printed here once, with exit code 1 for bad input and 2 for internal errors.
#include <CLI/CLI.hpp>

#include <cstdio>
#include <exception>
#include <iostream>

#include "commands.hpp"
#include "tessera/core/error.hpp"
#include "tessera/core/units.hpp"

namespace tessera::app {

std::int64_t EngineFlags::memory_bytes() const { return parse_byte_size(memory); }

void add_engine_flags(CLI::App& cmd, EngineFlags& flags) {
  cmd.add_option("--memory", flags.memory, "Memory budget for tiles in flight (e.g. 256M, 2G)")
      ->capture_default_str();
  cmd.add_option("--threads", flags.threads, "Worker threads (0 = all cores)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
}

}  // namespace tessera::app

int main(int argc, char** argv) {
  CLI::App app{"Tessera: out-of-core tiled raster processing and satellite stereo"};
  app.set_version_flag("--version", std::string("tessera ") + TESSERA_VERSION);
  app.require_subcommand(1);

  tessera::app::register_bench_command(app);
  tessera::app::register_raster_commands(app);
  tessera::app::register_match_commands(app);
  tessera::app::register_rpc_commands(app);
  tessera::app::register_rectify_commands(app);
  tessera::app::register_synth_commands(app);
  tessera::app::register_demo_commands(app);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const tessera::InternalError& e) {
    std::cerr << "tessera: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "tessera: error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
