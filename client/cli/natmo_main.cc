// natmo: the command-line tool. `natmo --help` lists the sub-commands.
#include <spdlog/spdlog.h>

#include "client/cli/commands.h"

int main(int argc, char** argv) {
  CLI::App app{"natmo - how natural does this motion look? (Ren et al. 2005, extended)"};
  app.require_subcommand(1);
  bool verbose = false;
  app.add_flag("-v,--verbose", verbose, "Debug logging");
  int exit_code = natmo::cli::kExitOk;
  natmo::cli::AddInspectCommand(app, &exit_code);
  natmo::cli::AddRemoteCommands(app, &exit_code);
  natmo::cli::AddReportCommand(app, &exit_code);
  natmo::cli::AddBenchLoadCommand(app, &exit_code);
  natmo::cli::AddBenchHostileCommand(app, &exit_code);
  natmo::cli::AddRigProfileCommand(app, &exit_code);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);
    return rc == 0 ? 0 : natmo::cli::kExitError;
  }
  return exit_code;
}
