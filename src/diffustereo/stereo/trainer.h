// Training steps of the stereo model: one optimiser step over random
// patches of the given pairs (Adam on L_d + lambda L_g, warm-up and cosine
// decay, an EMA of the weights), optionally averaged over ranks.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <vector>

#include "diffustereo/stereo/model.h"
#include "diffustereo/stereo/pair_data.h"

namespace diffustereo {

class DistributedGroup;  // distributed.h

struct TrainOptions {
  int patch = 96;               // patch side for the diffusion level
  int batch = 8;                // patches per step
  double learning_rate = 1e-3;  // peak, after the warm-up
  int warmup_steps = 200;       // linear warm-up from 0
  // Cosine decay from the peak to final_lr_fraction * peak at total_steps
  // (0: constant after the warm-up).
  int64_t total_steps = 0;
  double final_lr_fraction = 0.05;
  // Exponential moving average of the weights (what is bundled); the
  // decay ramps up as (1 + n) / (10 + n) over the first steps.
  double ema_decay = 0.999;
  double global_weight = 0.5;  // lambda of L_g
  // Pixels whose ground-truth residual (the coarse error) exceeds
  // hard_threshold_px weigh 1 + hard_weight in the loss: most pixels start
  // right, and an unweighted L1 is least by predicting no correction.
  double hard_weight = 0;
  double hard_threshold_px = 1.0;
  // costnet: pixels without a consistent coarse match (PairData::unmatched)
  // weigh 1 + unmatched_weight; they are where matching did not decide.
  double unmatched_weight = 2.0;
  int num_threads = 0;
  // Micro-batches of `batch` patches per step, their gradients averaged: one
  // process with accumulate = N steps exactly like N ranks with 1.
  int accumulate = 1;
  // Ranks to average the gradients with (not owned); null: this process alone.
  DistributedGroup* group = nullptr;
  void Check() const;
};

// Diffusion times are reported in three bands: t <= T/3, <= 2T/3, above.
constexpr int kTimeBands = 3;
int TimeBand(int t, int T);

struct TrainStepResult {
  double loss = 0;  // L_d + lambda L_g
  // Mean L1 diffusion loss of the batch's patches in each time band (NaN
  // where no patch fell into it).
  double band_loss[kTimeBands] = {};
  int band_count[kTimeBands] = {};
  // Some rank was asked to stop (Ctrl-C, SIGTERM): every rank stops after
  // this same step.
  bool stop_requested = false;
};

class StereoTrainer {
 public:
  StereoTrainer(StereoModel* model, const TrainOptions& options);
  ~StereoTrainer();
  // One Adam step at optimiser step `step` (for the learning rate), then an
  // EMA update. Pairs need gt_residual and gt_weight.
  TrainStepResult Step(const std::vector<const PairData*>& pairs, uint64_t seed,
                       int64_t step);
  double LearningRate(int64_t step) const;
  // The averaged weights (same config as the model).
  const StereoModel& ema() const;
  void SetEma(const StereoModel& weights);
  // Mean L1 diffusion loss of the EMA weights per time band over
  // `patches` fixed patches per band (deterministic for a seed).
  std::vector<double> ValidationLoss(const std::vector<const PairData*>& pairs,
                                     uint64_t seed, int patches);
  // Optimiser state for resuming.
  void SaveState(const std::filesystem::path& path) const;
  void LoadState(const std::filesystem::path& path);
  // A weighted sum of |w| over the weights: equal on ranks that start alike.
  double WeightChecksum() const;

 private:
  void AverageOverRanks(std::vector<float>* stats, int64_t step);
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace diffustereo
