// tessera: the command-line front end. Subcommands are registered by topic
// (see commands.hpp); errors from the library come back as exceptions and are
// printed here once, with exit code 1 for bad input and 2 for internal errors.
//
// The commands that need GDAL live in libtessera-gdal.so (plugins.hpp). The
// library is loaded before parsing when the command line names one of its
// commands (the first argument that is not an option); otherwise those
// commands are registered as placeholders with their descriptions, so that
// `tessera --help` lists every command while start-up loads nothing but the
// executable's own few libraries.
#include <CLI/CLI.hpp>
#include <malloc.h>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <exception>
#include <iostream>
#include <string_view>

#include "commands.hpp"
#include "plugins.hpp"
#include "tessera/core/error.hpp"

namespace {

// The command the command line asks for: the first argument that is not an
// option (the top level has only flags: --help, --version).
std::string_view requested_command(int argc, char** argv) {
  for (int i = 1; i < argc; ++i)
    if (argv[i][0] != '-') return argv[i];
  return {};
}

bool is_gdal_command(std::string_view name) {
  return std::any_of(tessera::app::kGdalCommands.begin(), tessera::app::kGdalCommands.end(),
                     [&](const tessera::app::PluginCommand& c) { return name == c.name; });
}

}  // namespace

int main(int argc, char** argv) {
  // One malloc arena for the process. glibc's default (8 per core) lets each
  // thread's arena keep its own high-water mark of freed memory, and the
  // large temporaries of OpenCV's SIFT, freed after every tile, are then
  // resident several times over: `tessera rectify` of a 1500^2 pair under
  // --memory 128M peaked at 213-273 MiB with the default, 187 MiB with one
  // arena, at the same CPU time.
  mallopt(M_ARENA_MAX, 1);
  CLI::App app{"Tessera: out-of-core tiled raster processing and satellite stereo"};
  app.set_version_flag("--version", std::string("tessera ") + TESSERA_VERSION);
  app.require_subcommand(1);

  try {
    tessera::app::register_bench_command(app);
    tessera::app::register_raster_commands(app);
    if (is_gdal_command(requested_command(argc, argv))) {
      tessera::app::gdal_library().register_commands(app);
    } else {
      for (const tessera::app::PluginCommand& c : tessera::app::kGdalCommands) {
        auto* stub = app.add_subcommand(c.name, c.description);
        stub->allow_extras();
        stub->callback([name = c.name] {
          TESSERA_ASSERT(false, "placeholder of command '", name, "' ran instead of the GDAL library's");
        });
      }
    }
    // `tessera nosuch --help` must not print the main help and succeed.
    if (const std::string_view name = requested_command(argc, argv); !name.empty()) {
      bool known = false;
      for (const CLI::App* sub : app.get_subcommands([](const CLI::App*) { return true; }))
        known = known || sub->get_name() == name;
      if (!known) {
        std::cerr << "tessera: error: no command '" << name << "' (tessera --help lists them)\n";
        return 1;
      }
    }
    app.parse(argc, argv);
    // A command's output on stdout that could not be written (a full disk,
    // /dev/full, a closed pipe) is a failure, not a success.
    std::cout.flush();
    if (!std::cout || std::fflush(stdout) != 0 || std::ferror(stdout)) {
      std::cerr << "tessera: error: could not write the output to stdout (disk full or pipe closed?)\n";
      return 1;
    }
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
