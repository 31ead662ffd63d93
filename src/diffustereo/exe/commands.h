// Subcommands of the `diffustereo` CLI: each registers its options on a
// CLI11 subcommand and calls a library function.
#pragma once

#include <CLI/CLI.hpp>

namespace diffustereo {

void RegisterImportCommand(CLI::App& app);
void RegisterExportCommand(CLI::App& app);
void RegisterInfoCommand(CLI::App& app);
void RegisterMasksCommand(CLI::App& app);
void RegisterDemoCommand(CLI::App& app);
void RegisterSynthCommands(CLI::App& app);
void RegisterCoarseCommands(CLI::App& app);
void RegisterStereoCommand(CLI::App& app);
void RegisterEvalStereoCommand(CLI::App& app);
void RegisterTrainCommand(CLI::App& app);
void RegisterFuseCommand(CLI::App& app);
void RegisterReconstructCommand(CLI::App& app);

struct ReconstructResult;
// The stage timings, metrics and paths of a reconstruct, on stdout.
void PrintReconstructSummary(const ReconstructResult& result);

}  // namespace diffustereo
