// isowave: the command-line entry point. Subcommands: info, render, bench, serve, token.
#include <cstdio>
#include <exception>
#include <string>

#include "isowave/commands.h"

int main(int argc, char** argv) {
  CLI::App app{"isowave — multiresolution isosurface rendering of volume data (B-spline fields, spline wavelets, "
               "exact ray casting)"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "isowave 0.1.0");
  iso::cli::register_info(app);
  iso::cli::register_render(app);
  iso::cli::register_serve(app);
  iso::cli::register_token(app);
#ifdef ISO_HAVE_BENCH
  iso::cli::register_bench(app);
#endif
  // A misspelt command would otherwise be reported as "A subcommand is required".
  if (argc > 1 && argv[1][0] != '-') {
    std::string known;
    bool found = false;
    for (const CLI::App* sub : app.get_subcommands({})) {
      known += (known.empty() ? "" : ", ") + sub->get_name();
      found = found || sub->get_name() == argv[1];
    }
    if (!found) {
      std::fprintf(stderr, "isowave: unknown command '%s' (commands: %s; --help lists them)\n", argv[1], known.c_str());
      return 109;  // CLI11's exit code for extras it does not expect
    }
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // Also CLI::RuntimeError (a subcommand's exit code, e.g. serve's), which derives from ParseError.
    return app.exit(e);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "isowave: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
