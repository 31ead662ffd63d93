// The networks F_g and F_theta with their weights, behind a torch-free
// interface (the torch modules are in model_impl.h, inside this module).
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <opencv2/core.hpp>
#include <vector>

#include "diffustereo/stereo/model_file.h"
#include "diffustereo/stereo/pair_data.h"

namespace diffustereo {

struct StereoNets;  // model_impl.h

// Move-only.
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

 private:
  friend const StereoNets& NetsOf(const StereoModel& model);
  friend StereoNets& NetsOf(StereoModel* model);
  StereoModel();
  std::unique_ptr<StereoNets> nets_;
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
