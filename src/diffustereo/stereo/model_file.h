// The model file, without torch (so it can be fuzzed and read anywhere):
//
//   8 bytes  "DSTEREO\0"
//   4 bytes  format version (uint32, little-endian), 1
//   8 bytes  header length L (uint64)
//   L bytes  JSON: config, tensors [{name, shape}], payload_bytes,
//            checksum_fnv1a64 (hex of FNV-1a 64 over the payload)
//   payload  float32 tensors in header order, C order
#pragma once

#include <cstddef>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace diffustereo {

struct StereoModelConfig {
  // "diffusion", "nodiff", or "costnet": a cost-volume classifier over
  // residual labels around the coarse flow (one pass, no time steps).
  std::string method = "diffusion";
  int base_channels = 12;   // UNet width at full resolution
  int levels = 3;           // UNet resolutions (full, 1/2, 1/4, ...)
  int global_channels = 8;  // features the global net hands down
  int global_size = 128;    // global level works on a G x G crop
  int time_dim = 32;        // 2..1024, even
  int T = 30;               // diffusion steps in training
  // y = residual / scale; y_T ~ N(0, 1). 4 px: the matching coarse stage
  // is off by 1.2-2 px on average, 92-95 % of pixels within 3 px.
  double residual_scale_px = 4;
  double max_residual_px = 24;  // training targets are clamped to this
  // Matching evidence (0 = none, the first bundled models): a shared
  // feature net of this many channels runs once per image, and at every
  // step n's features are correlated with m's at the current estimate
  // + k * spacing along e, k = -corr_radius..corr_radius, for each spacing
  // (offset 0 once). Defaults: 8 channels x 13 offsets (0, +-0.5, 1, 1.5,
  // 3, 4.5, 9 px), 1.4x the cost of a step without them; 16 x 21 cost 2.6x
  // (grid-sample gradients dominate a training step).
  int feature_channels = 8;
  int corr_radius = 2;
  std::vector<double> corr_spacings_px = {0.5, 1.5, 4.5};
  // Classical evidence at the same offsets (0 = none): ZNCC of grey
  // zncc_window^2 windows of m and of n warped there. Needs no training, so
  // it is informative from the first step, where learned features are not.
  int zncc_window = 0;
  // costnet: ZNCC (zncc_window) at the coarse flow + k * cost_step_px along
  // e, k = -cost_radius..cost_radius, one label each.
  int cost_radius = 24;
  double cost_step_px = 0.5;
  // 2: also the curve of a third view o at the depths of those labels
  // (PairData::AddThirdView), and where o sees the surface.
  int cost_views = 1;
  bool IsCostNet() const { return method == "costnet"; }
  int NumOffsets() const {
    if (IsCostNet()) return 2 * cost_radius + 1;
    return static_cast<int>(corr_spacings_px.size()) * 2 * corr_radius + 1;
  }
  int CorrelationChannels() const {
    return ((feature_channels > 0) + (zncc_window > 0)) * NumOffsets();
  }
  // What the model was trained on (free text / numbers for the card).
  nlohmann::json trained_on = nlohmann::json::object();
  int64_t train_steps = 0;
  void Check() const;
  nlohmann::json ToJson() const;
  static StereoModelConfig FromJson(const nlohmann::json& j,
                                    const std::string& what);
};

struct ModelFileTensor {
  std::string name;
  std::vector<int64_t> shape;
  int64_t numel = 0;
};

struct ModelFile {
  StereoModelConfig config;
  std::vector<ModelFileTensor> tensors;
  size_t payload_offset = 0;  // into the parsed bytes
};

// Checks the container: magic, version, header JSON, config, tensor list,
// payload size and checksum. Throws Error starting with `what` otherwise.
// Whether the tensors fit the architecture is StereoModel::Load's check.
ModelFile ParseModelFile(const std::string& bytes, const std::string& what);

// The bytes of a model file; `payload` holds the tensors' float32 values.
std::string SerializeModelFile(const StereoModelConfig& config,
                               int64_t num_parameters,
                               const std::vector<ModelFileTensor>& tensors,
                               const std::string& payload);

}  // namespace diffustereo
