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
  std::vector<std::string> data, validation;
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
  cmd->add_option("--method", o->training.method,
                  "diffusion | nodiff | costnet")
      ->capture_default_str();
  cmd->add_option("--levels", o->training.config.levels, "UNet resolutions")
      ->capture_default_str();
  cmd->add_option("--cost-radius", o->training.config.cost_radius,
                  "costnet: labels on each side of the coarse flow")
      ->capture_default_str();
  cmd->add_option("--cost-step", o->training.config.cost_step_px,
                  "costnet: pixels between labels along the epipolar line")
      ->capture_default_str();
  cmd->add_option("--cost-views", o->training.config.cost_views,
                  "costnet: 2 adds the matching curve of a third view (the "
                  "nearest ring camera on the reference's other side)")
      ->capture_default_str();
  cmd->add_option("--unmatched-weight", o->training.train.unmatched_weight,
                  "costnet: extra loss weight of pixels the coarse stage did "
                  "not match")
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
  cmd->add_option("--feature-channels", o->training.config.feature_channels,
                  "Matching features per pixel (0: no correlation inputs)")
      ->capture_default_str();
  cmd->add_option("--corr-radius", o->training.config.corr_radius,
                  "Correlation samples on each side of the estimate")
      ->capture_default_str();
  cmd->add_option("--zncc-window", o->training.config.zncc_window,
                  "ZNCC window at the correlation offsets (0: none)")
      ->capture_default_str();
  cmd->add_option("--residual-scale", o->training.config.residual_scale_px,
                  "Residual scale S in pixels (y = residual / S)")
      ->capture_default_str();
  cmd->add_option("--max-residual", o->training.config.max_residual_px,
                  "Training targets are clamped to this many pixels")
      ->capture_default_str();
  cmd->add_option("--val", o->validation,
                  "Validation captures (repeatable; never the evaluation "
                  "people)");
  cmd->add_option("--validate-every", o->training.validate_every,
                  "Steps between validations")
      ->capture_default_str();
  cmd->add_option("--validation-pairs", o->training.validation_pairs,
                  "Whole pairs scored at 10 steps per validation")
      ->capture_default_str();
  cmd->add_option("--coarse", o->training.coarse,
                  "Coarse depth to train on: mvs (the coarse stage) | hull")
      ->capture_default_str();
  cmd->add_option("--perturbation", o->training.coarse_perturbation_m,
                  "Smooth random offset of the coarse depth on half the "
                  "pairs (m)")
      ->capture_default_str();
  cmd->add_flag("--prepare", o->training.prepare_only,
                "Only compute the coarse depth of every capture (cached in "
                "MODEL.dsm.cache/) and exit");
  cmd->add_flag("!--no-augment", o->training.augment,
                "No colour / noise / blur augmentation");
  cmd->add_option("--warmup", o->training.train.warmup_steps,
                  "Steps of linear learning-rate warm-up")
      ->capture_default_str();
  cmd->add_option("--final-lr", o->training.train.final_lr_fraction,
                  "Learning rate at the last step, as a fraction of --lr")
      ->capture_default_str();
  cmd->add_option("--ema", o->training.train.ema_decay,
                  "Decay of the weights' moving average")
      ->capture_default_str();
  cmd->add_option("--hard-weight", o->training.train.hard_weight,
                  "Extra loss weight of pixels whose coarse error exceeds "
                  "--hard-threshold")
      ->capture_default_str();
  cmd->add_option("--hard-threshold", o->training.train.hard_threshold_px,
                  "Coarse error (px) above which a pixel is hard")
      ->capture_default_str();
  cmd->add_option("--accumulate", o->training.train.accumulate,
                  "Micro-batches of --batch patches per step (gradients "
                  "averaged)")
      ->capture_default_str();
  cmd->add_option("--world-size", o->training.distributed.world_size,
                  "Data-parallel ranks (default: $WORLD_SIZE, else "
                  "$SLURM_NTASKS under srun, else 1)");
  cmd->add_option("--rank", o->training.distributed.rank,
                  "This process's rank (default: $RANK or $SLURM_PROCID)");
  cmd->add_option("--master-addr", o->training.distributed.master_addr,
                  "Address of rank 0 (default: $MASTER_ADDR, else "
                  "$SLURM_LAUNCH_NODE_IPADDR, else 127.0.0.1)");
  cmd->add_option("--master-port", o->training.distributed.master_port,
                  "Port of rank 0 (default: $MASTER_PORT, else 20000 + "
                  "$SLURM_JOB_ID % 20000, else 29500)");
  cmd->add_option("--dist-timeout", o->training.distributed.timeout_s,
                  "Seconds to wait for the other ranks before stopping")
      ->capture_default_str();
  cmd->add_option("--threads", o->training.train.num_threads,
                  "Threads (0: all cores)")
      ->capture_default_str();
  cmd->callback([o, cmd] {
    if (o->training.method == "costnet") {
      // A costnet reads ZNCC curves, not learned features.
      if (cmd->count("--feature-channels") == 0)
        o->training.config.feature_channels = 0;
      if (cmd->count("--zncc-window") == 0) o->training.config.zncc_window = 7;
    }
    for (const auto& d : o->data) o->training.data.push_back(d);
    for (const auto& d : o->validation) o->training.validation.push_back(d);
    o->training.model_path = o->out;
    o->training.distributed =
        DistributedFromEnvironment(o->training.distributed);
    o->training.progress = [](const std::string& s) { LogInfo("{}", s); };
    const int64_t steps = TrainStereoModel(o->training);
    std::cout << fmt::format("{}: {} steps\n", o->out, steps);
  });
}

}  // namespace diffustereo
