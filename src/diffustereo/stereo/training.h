// Training the stereo model on captures with ground truth (synthetic ones):
// view pairs 20-50 degrees apart, coarse depth from the visual hull (cached,
// randomly perturbed), occluded pixels filtered out, Adam on L_d + lambda L_g,
// checkpoints and resume.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "diffustereo/stereo/stereo.h"

namespace diffustereo {

struct TrainingOptions {
  std::vector<std::filesystem::path> data;  // dirs of captures (or captures)
  std::filesystem::path model_path;         // output; checkpoints go here
  std::string method = "diffusion";
  int64_t steps = 20000;  // total optimiser steps
  bool resume = false;    // continue model_path's run
  uint64_t seed = 0;
  int pool = 32;           // pairs held in memory
  int refresh_every = 25;  // steps between replacing one pooled pair
  int checkpoint_every = 200;
  double min_angle_deg = 20, max_angle_deg = 50;
  double hull_voxel_m = 0.006;
  double coarse_perturbation_m = 0.008;  // smooth random offset of D_c
  TrainOptions train;
  StereoModelConfig config;  // for a new model
  std::function<void(const std::string&)> progress;
  void Check() const;
};

// Captures with cameras.json and gt/depth under the data dirs.
std::vector<std::filesystem::path> FindTrainingCaptures(
    const std::vector<std::filesystem::path>& data);

// Runs (or resumes) training; returns the number of steps done in total.
int64_t TrainStereoModel(const TrainingOptions& options);

}  // namespace diffustereo
