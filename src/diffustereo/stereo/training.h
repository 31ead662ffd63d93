// Training the stereo model on captures with ground truth (synthetic ones):
// view pairs 20-50 degrees apart, coarse depth from the pipeline's coarse
// stage on the ring cameras (cached, lightly perturbed), photometric
// augmentation, occluded pixels filtered out, Adam on L_d + lambda L_g with
// warm-up and cosine decay, an EMA of the weights, validation on captures
// outside training (best checkpoint kept), checkpoints and resume.
//
// Files next to MODEL.dsm: MODEL.dsm (EMA weights, the usable model),
// MODEL.dsm.raw (raw weights), MODEL.dsm.adam (optimiser), MODEL.dsm.train.json
// (losses per time band, validation), MODEL.best.dsm (best validation).
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "diffustereo/geometry/rig.h"
#include "diffustereo/stereo/distributed.h"
#include "diffustereo/stereo/model_file.h"
#include "diffustereo/stereo/trainer.h"

namespace diffustereo {

struct TrainingOptions {
  std::vector<std::filesystem::path> data;  // dirs of captures (or captures)
  // Validation captures (with extra<angle> cameras or a ring); empty: none.
  std::vector<std::filesystem::path> validation;
  int validate_every = 500;          // steps between validations
  int validation_pairs = 4;          // whole pairs scored by AvgErr at 10 steps
  int validation_patches = 48;       // fixed patches per time band for the loss
  std::filesystem::path model_path;  // output; checkpoints go here
  std::string method = "diffusion";
  int64_t steps = 20000;  // total optimiser steps
  bool resume = false;    // continue model_path's run
  uint64_t seed = 0;
  int pool = 32;           // pairs held in memory
  int refresh_every = 25;  // steps between replacing one pooled pair
  int checkpoint_every = 200;
  double min_angle_deg = 20, max_angle_deg = 50;
  // "mvs": the pipeline's coarse stage (hull + matching) on the ring
  // cameras; "hull": the visual hull alone (the first bundled models).
  std::string coarse = "mvs";
  double hull_voxel_m = 0.004;
  double coarse_perturbation_m = 0.002;  // smooth random offset of D_c
  bool augment = true;  // colour, brightness, noise and blur per image
  // Only fill the coarse cache (MODEL.dsm.cache) of every capture and exit.
  bool prepare_only = false;
  TrainOptions train;
  // Data-parallel ranks (world_size 1: this process alone). Every rank runs
  // TrainStereoModel with the same options but its own rank.
  DistributedOptions distributed;
  StereoModelConfig config;  // for a new model
  std::function<void(const std::string&)> progress;
  void Check() const;
};

// Random photometric change of an 8-bit BGR image, as between real cameras:
// gain and white balance, offset, gamma, blur, sensor noise.
cv::Mat AugmentImage(const cv::Mat& bgr, uint64_t seed);

// costnet's third view of the pair (m, n) of a training or evaluation capture:
// ThirdView among its ring cameras (not the "extra<deg>" ones); -1 if none.
int RingThirdView(const Rig& rig, const RingLayout& layout, int m, int n);

// Captures with cameras.json and gt/depth under the data dirs.
std::vector<std::filesystem::path> FindTrainingCaptures(
    const std::vector<std::filesystem::path>& data);

// Runs (or resumes) training; returns the number of steps done in total.
int64_t TrainStereoModel(const TrainingOptions& options);

}  // namespace diffustereo
