// Diffusion-based stereo (paper Sec. 3.2) behind a torch-free interface.
//
// A view pair (m, n) with a coarse depth of m is refined along the epipolar
// direction only: the refined flow is x_c + e * r, r a scalar residual in
// pixels. Methods: `coarse` (r = 0), `classical` (ZNCC search along e),
// `nodiff` (the network as a deterministic iterative refiner, trained
// without noise) and `diffusion` (the paper's reverse process).
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <string>

#include "diffustereo/coarse/mvs.h"
#include "diffustereo/geometry/camera.h"
#include "diffustereo/geometry/pair_geometry.h"
#include "diffustereo/stereo/model_file.h"

namespace diffustereo {

class DistributedGroup;  // distributed.h

enum class StereoMethod { kCoarse, kClassical, kNoDiff, kDiffusion };
StereoMethod ParseStereoMethod(const std::string& name);  // throws Error
const char* StereoMethodName(StereoMethod method);

// Everything about a view pair that refinement reads (all H x W of view m).
struct PairData {
  Camera m, n;               // undistorted
  cv::Mat image_m, image_n;  // BGR8 (image_n at n's size)
  cv::Mat coarse_depth;      // CV_32F, camera-z metres, 0 = none
  cv::Mat valid;             // CV_8U: coarse depth > 0 and the flow exists
  cv::Mat flow;              // CV_32FC2 coarse flow x_c (pixels of n)
  cv::Mat epipolar;          // CV_32FC2 unit e^m
  // Supervision, for training and evaluation (may be empty):
  cv::Mat gt_residual;  // CV_32F: (x_gt - x_c) . e, pixels
  cv::Mat gt_weight;    // CV_8U: GT visible in n and valid
  uint64_t serial = 0;  // unique per MakePairData call (cache key)
};

// Builds PairData; `gt_depth_m`/`gt_depth_n` may be empty. `mask_m` (may be
// empty) limits the valid pixels to the person.
PairData MakePairData(const Camera& m, const Camera& n, const cv::Mat& image_m,
                      const cv::Mat& image_n, const cv::Mat& mask_m,
                      const cv::Mat& coarse_depth_m, const cv::Mat& gt_depth_m,
                      const cv::Mat& gt_depth_n, double beta_m = kEpipolarBetaM,
                      double visibility_tolerance_m = kVisibilityToleranceM);

// The networks F_g and F_theta with their weights. Move-only.
class StereoModel {
 public:
  // Untrained, weights from `seed`.
  static StereoModel Create(const StereoModelConfig& config, uint64_t seed);
  // Reads a model file; throws Error naming the file on a wrong magic,
  // version, header, shape, size or checksum.
  static StereoModel Load(const std::filesystem::path& path);
  // Atomic write: header (JSON) + float32 tensors + FNV-1a checksum.
  void Save(const std::filesystem::path& path) const;

  const StereoModelConfig& config() const;
  StereoModelConfig& mutable_config();
  int64_t NumParameters() const;
  // Receptive-field radius of the diffusion net in pixels: tiles overlap by
  // twice this, so tiled inference equals whole-image inference.
  int ReceptiveRadius() const;

  StereoModel(StereoModel&&) noexcept;
  StereoModel& operator=(StereoModel&&) noexcept;
  ~StereoModel();

  struct Impl;
  Impl* impl() const { return impl_.get(); }

 private:
  StereoModel();
  std::unique_ptr<Impl> impl_;
};

struct InferenceOptions {
  int steps = 10;       // 30, 10 or 5: strided reverse process
  int tile = 512;       // tile side (pixels); memory is bounded by it
  int num_threads = 0;  // 0 = all cores
  uint64_t seed = 0;    // noise of the reverse process
  // false: the DDPM posterior step with fresh noise (the paper); true: the
  // deterministic DDIM step (eta = 0) from the same start noise.
  bool deterministic = false;
  // Called after each reverse step with (steps done, steps in all).
  std::function<void(int, int)> on_step;
  void Check(int T) const;
};

struct PairRefinement {
  cv::Mat residual_px;  // CV_32F along e (0 where invalid)
  cv::Mat flow;         // CV_32FC2 refined flow
  cv::Mat depth;        // CV_32F refined depth of m (0 = none)
};

// Flow x_c + e r and its triangulated depth.
PairRefinement FinishRefinement(const PairData& pair,
                                const cv::Mat& residual_px);

// The network's refinement (method from the model: diffusion or nodiff).
PairRefinement RefineWithModel(const StereoModel& model, const PairData& pair,
                               const InferenceOptions& options);

// For tests: one forward of the diffusion net at time t on the whole valid
// area (tile = 0) or tiled; returns the estimate of y_0 (normalised).
cv::Mat PredictY0(const StereoModel& model, const PairData& pair,
                  const cv::Mat& y_t, int t, int tile);

// Classical: the coarse stage's matcher (coarse/mvs.h) on the pair, in a
// band of +- band_m around the coarse depth. `matched` (optional) receives
// the pixels with a confident match (CV_8U); the rest keep the coarse flow.
struct ClassicalOptions {
  double band_m = 0.03;
  MvsOptions matcher = StrictMatcher();
  void Check() const;
  // Around a good coarse surface only strong matches are worth more than
  // the coarse flow: ZNCC >= 0.8 (chosen on validation seeds 2000-2001).
  static MvsOptions StrictMatcher() {
    MvsOptions o;
    o.max_match_cost = 0.2;
    return o;
  }
};
PairRefinement RefineClassical(const PairData& pair,
                               const ClassicalOptions& options,
                               cv::Mat* matched = nullptr);

// Training (one optimiser step over random patches of the given pairs).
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

// Copies every weight of `from` into `to` (same architecture).
void CopyWeights(const StereoModel& from, StereoModel* to);
// Sum of |a - b| over all weights (same architecture); with `largest`, the
// largest |a - b| of one weight instead.
double WeightDistance(const StereoModel& a, const StereoModel& b,
                      bool largest = false);

// The matching evidence the denoiser sees with n sampled at residual
// `residual_px` (CV_32F): one CV_32F map per correlation offset (config
// order, see CorrelationOffsetsPx) for the learned features, then one per
// offset for ZNCC (if zncc_window), 0 where invalid. Empty for a model
// with neither.
std::vector<cv::Mat> CorrelationMaps(const StereoModel& model,
                                     const PairData& pair,
                                     const cv::Mat& residual_px);
std::vector<double> CorrelationOffsetsPx(const StereoModelConfig& config);

}  // namespace diffustereo
