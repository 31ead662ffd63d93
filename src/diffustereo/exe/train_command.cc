// train: the stereo model on captures with ground truth.
#include <fmt/format.h>

#include <iostream>
#include <memory>

#include "diffustereo/exe/commands.h"
#include "diffustereo/stereo/training.h"
#include "diffustereo/util/log.h"

namespace diffustereo {

namespace {

struct TrainCommandOptions {
  std::vector<std::string> data;
  std::string out;
  TrainingOptions training;
};
}  // namespace

void RegisterTrainCommand(CLI::App& app) {
  auto o = std::make_shared<TrainCommandOptions>();
  CLI::App* cmd =
      app.add_subcommand("train",
                         "Train the stereo model on captures with ground truth "
                         "(Ctrl-C saves a checkpoint; --resume continues)");
  cmd->add_option("--data", o->data, "Directory of captures (repeatable)")
      ->required();
  cmd->add_option("-o,--output", o->out, "Model file to write")->required();
  cmd->add_option("--steps", o->training.steps, "Total optimiser steps")
      ->capture_default_str();
  cmd->add_flag("--resume", o->training.resume, "Continue the run in --output");
  cmd->add_option("--method", o->training.method, "diffusion | nodiff")
      ->capture_default_str();
  cmd->add_option("--seed", o->training.seed, "Seed")->capture_default_str();
  cmd->add_option("--refresh-every", o->training.refresh_every,
                  "Steps between replacing one pooled pair by a new one")
      ->capture_default_str();
  cmd->add_option("--pool", o->training.pool, "Pairs held in memory")
      ->capture_default_str();
  cmd->add_option("--patch", o->training.train.patch, "Patch side")
      ->capture_default_str();
  cmd->add_option("--batch", o->training.train.batch, "Patches per step")
      ->capture_default_str();
  cmd->add_option("--lr", o->training.train.learning_rate, "Adam learning rate")
      ->capture_default_str();
  cmd->add_option("--checkpoint-every", o->training.checkpoint_every,
                  "Steps between checkpoints")
      ->capture_default_str();
  cmd->add_option("--base-channels", o->training.config.base_channels,
                  "UNet width")
      ->capture_default_str();
  cmd->callback([o] {
    for (const auto& d : o->data) o->training.data.push_back(d);
    o->training.model_path = o->out;
    o->training.progress = [](const std::string& s) { LogInfo("{}", s); };
    const int64_t steps = TrainStereoModel(o->training);
    std::cout << fmt::format("{}: {} steps\n", o->out, steps);
  });
}

}  // namespace diffustereo
