// Subcommands of the `diffustereo` CLI: each registers its options on a
// CLI11 subcommand and calls a library function.
#pragma once

#include <CLI/CLI.hpp>
#include <string>

#include "diffustereo/pipeline/reconstruct.h"

namespace diffustereo {

void RegisterImportCommand(CLI::App& app);
void RegisterExportCommand(CLI::App& app);
void RegisterInfoCommand(CLI::App& app);
void RegisterMasksCommand(CLI::App& app);
void RegisterDemoCommand(CLI::App& app);
void RegisterSynthCommands(CLI::App& app);
void RegisterCoarseCommands(CLI::App& app);
void RegisterBodyCommands(CLI::App& app);
void RegisterStereoCommand(CLI::App& app);
void RegisterEvalStereoCommand(CLI::App& app);
void RegisterTrainCommand(CLI::App& app);
void RegisterFuseCommand(CLI::App& app);
void RegisterTextureCommands(CLI::App& app);  // texture, eval-texture
void RegisterReconstructCommand(CLI::App& app);
void RegisterReconstructBatchCommand(CLI::App& app);

// reconstruct's options, shared with reconstruct-batch (which checks the
// ones it passes on).
struct ReconstructCliOptions {
  std::string capture, out, method = "classical", coarse_method = "mvs";
  std::string background;
  ReconstructOptions reconstruct;
  void Finish();  // the strings into `reconstruct`
};
void AddReconstructOptions(CLI::App* cmd, ReconstructCliOptions& options);

struct TextureStageOptions;
struct TextureStageResult;
// --atlas, --texture-faces, --views, --exclude-views, ... (texture and
// reconstruct --texture).
void AddTextureOptions(CLI::App* cmd, TextureStageOptions& options);
void PrintTextureSummary(const TextureStageResult& result);

struct PhotoGateOptions;
// --no-photo-gate and the --gate-* options.
void AddPhotoGateOptions(CLI::App* cmd, bool* enabled, PhotoGateOptions* gate);
// --costnet-alone and --min-confidence (stereo, eval-stereo).
void AddCostNetOptions(CLI::App* cmd, bool* keeps_classical,
                       double* min_confidence);

struct ReconstructResult;
// The stage timings, metrics and paths of a reconstruct, on stdout.
void PrintReconstructSummary(const ReconstructResult& result);

}  // namespace diffustereo
