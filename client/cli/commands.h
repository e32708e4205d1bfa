// Sub-commands of the `natmo` CLI. Each registers its options on the app and returns the
// callback's exit code through `*exit_code`: 0 success (or natural), 1 unnatural, 2 error.
#pragma once

#include <CLI/CLI.hpp>

namespace natmo::cli {

constexpr int kExitOk = 0;
constexpr int kExitUnnatural = 1;
constexpr int kExitError = 2;

void AddInspectCommand(CLI::App& app, int* exit_code);
void AddRemoteCommands(CLI::App& app, int* exit_code);
void AddReportCommand(CLI::App& app, int* exit_code);
void AddBenchLoadCommand(CLI::App& app, int* exit_code);
void AddBenchHostileCommand(CLI::App& app, int* exit_code);
void AddRigProfileCommand(CLI::App& app, int* exit_code);

}  // namespace natmo::cli
