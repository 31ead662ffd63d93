// Internal: the torch networks behind StereoModel. Included only by the
// stereo module's .cc files (torch headers stay here).
#pragma once

#include <torch/torch.h>

#include <utility>
#include <vector>

#include "diffustereo/stereo/model.h"
#include "diffustereo/stereo/pair_data.h"
#include "diffustereo/stereo/schedule.h"

namespace diffustereo {

// conv3x3 - SiLU (+ time bias) - conv3x3, residual, SiLU. No normalisation
// layers: the nets stay translation-equivariant, so tiles agree exactly.
struct BlockImpl : torch::nn::Module {
  BlockImpl(int in, int out, int time_dim);
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& temb);
  torch::nn::Conv2d c1{nullptr}, c2{nullptr}, skip{nullptr};
  torch::nn::Linear time{nullptr};
};
TORCH_MODULE(Block);

struct UNetImpl : torch::nn::Module {
  UNetImpl(int in, int out, int base, int levels, int time_dim);
  // (output #B x out x H x W, last full-resolution features #B x base x H x W)
  // H, W must be multiples of 2^(levels - 1).
  std::pair<torch::Tensor, torch::Tensor> forward(const torch::Tensor& x,
                                                  const torch::Tensor& temb);
  int levels;
  torch::nn::Conv2d stem{nullptr}, head{nullptr};
  std::vector<Block> enc, dec;
};
TORCH_MODULE(UNet);

// Sinusoidal embedding of t / T followed by a small MLP.
struct TimeEmbeddingImpl : torch::nn::Module {
  explicit TimeEmbeddingImpl(int dim);
  torch::Tensor forward(const torch::Tensor& t01);  // #B -> #B x dim
  int dim;
  torch::nn::Linear l1{nullptr}, l2{nullptr};
};
TORCH_MODULE(TimeEmbedding);

// Per-pixel features for matching: four 3x3 convs (radius 4 px, like a 9x9
// window), unit length per pixel so that a correlation is a cosine.
struct FeatureNetImpl : torch::nn::Module {
  explicit FeatureNetImpl(int channels);
  torch::Tensor forward(const torch::Tensor& image);  // #B x 3 x H x W
  static constexpr int kRadius = 4;
  std::vector<torch::nn::Conv2d> convs;
};
TORCH_MODULE(FeatureNet);

constexpr int kGlobalInputs = 12;  // Im 3, In warped 3, diff 3, e 2, valid 1
constexpr int kDiffusionBase =
    14;                          // Im 3, Iw 3, diff 3, y 1, e 2, valid 1, Rg 1
constexpr int kCostNetBase = 7;  // Im 3, e 2, valid 1, unmatched 1
constexpr int kCostNetPeak = 2;  // labels each side of the winner decoded

// The networks behind a StereoModel.
struct StereoNets {
  StereoModelConfig config;
  DiffusionSchedule schedule;
  // Inference is logically const; torch modules are not.
  mutable UNet global{nullptr};
  mutable torch::nn::Conv2d global_features{
      nullptr};  // base -> global_channels
  mutable UNet diffusion{nullptr};
  mutable TimeEmbedding time{nullptr};
  mutable FeatureNet features{nullptr};  // only if config.feature_channels
  // costnet: `diffusion` is the cost net (no global level, no time), and the
  // logits are its output + cost_gain * the ZNCC curve.
  torch::Tensor cost_gain;
  torch::Tensor cost_gain_o;  // cost_views 2: the same for o's curve
  std::shared_ptr<torch::nn::Module> root;  // every module, named, for saving

  explicit StereoNets(const StereoModelConfig& c);
  std::vector<std::pair<std::string, torch::Tensor>> NamedParameters() const;
};

// The networks of a model: read-only for inference, writable for training.
const StereoNets& NetsOf(const StereoModel& model);
StereoNets& NetsOf(StereoModel* model);

// Per-pair tensors of a rectangular region of view m (#C x H x W).
struct RegionTensors {
  int x0 = 0, y0 = 0, width = 0, height = 0;  // region in m's pixels
  torch::Tensor image_m;    // 3 x H x W in [-1, 1], 0 outside the image
  torch::Tensor flow;       // 2 x H x W
  torch::Tensor epipolar;   // 2 x H x W
  torch::Tensor valid;      // 1 x H x W (0/1)
  torch::Tensor global;     // (1 + Cg) x H x W: upsampled R_g and features
  torch::Tensor image_n;    // 1 x 3 x Hn x Wn in [-1, 1]: all of view n
  torch::Tensor grey_n;     // 1 x 1 x Hn x Wn, its grey (ZNCC; may be empty)
  torch::Tensor unmatched;  // 1 x H x W: no consistent coarse match (may be
                            // undefined: unknown, read as 0)
  // A third view (PairData::AddThirdView; undefined: none): flow_o and
  // step_o 2 x H x W, seen_o 1 x H x W, grey_o 1 x 1 x Ho x Wo.
  torch::Tensor flow_o, step_o, seen_o, grey_o;
  // With matching evidence: m's features over the region (F x H x W) and
  // n's over a window of n whose pixel (0, 0) is n's (feat_n_x0, feat_n_y0).
  torch::Tensor feat_m;  // F x H x W
  torch::Tensor feat_n;  // 1 x F x Hf x Wf
  int feat_n_x0 = 0, feat_n_y0 = 0;
};

// Features of an image (3 x H x W in [-1, 1]) -> F x H x W.
torch::Tensor ImageFeatures(const StereoNets& model,
                            const torch::Tensor& image);

// Correlations of m's features with n's at (qx, qy) + o e for every offset
// o of the config: #C x H x W (C = config.CorrelationChannels()).
torch::Tensor Correlation(const StereoNets& model, const RegionTensors& r,
                          const torch::Tensor& qx, const torch::Tensor& qy);

// Mean of the colour channels: ... x 3 x H x W -> ... x 1 x H x W.
torch::Tensor GreyImage(const torch::Tensor& image);

// costnet: the input over a region, kCostNetBase + labels channels
// (Im, e, valid, unmatched, then the ZNCC curve at the coarse flow); with
// cost_views 2 then labels + 1 more: o's curve at the same depths (0 where
// o does not see the surface) and seen_o.
torch::Tensor CostNetInput(const StereoNets& model, const RegionTensors& r);
// #B x labels x H x W logits from #B x channels x H x W inputs.
torch::Tensor CostNetLogits(const StereoNets& model,
                            const torch::Tensor& input);
// One pair's logits (labels x H x W) -> (residual px, confidence), each
// 1 x H x W: the mean label of the winner's +-kCostNetPeak labels under the
// softmax, and the probability they hold.
std::pair<torch::Tensor, torch::Tensor> DecodeCostNet(
    const StereoModelConfig& config, const torch::Tensor& logits);

// ZNCC of grey windows of m with n warped to (qx, qy) + o e, for every offset
// o of the config: #O x H x W (needs image_m, image_n, epipolar).
torch::Tensor Zncc(const StereoNets& model, const RegionTensors& r,
                   const torch::Tensor& qx, const torch::Tensor& qy);

// Offsets (pixels along e) at which Correlation samples, in channel order.
std::vector<double> CorrelationOffsets(const StereoModelConfig& config);

// Image (BGR8) -> 3 x H x W float in [-1, 1] (RGB).
torch::Tensor ImageTensor(const cv::Mat& bgr);
torch::Tensor MatTensor(const cv::Mat& m);  // CV_32F(C1/C2) -> C x H x W

// The global level's inputs for a pair: everything at G x G over a square
// crop around the valid pixels (full-res x = scale * g + offset).
struct GlobalInputs {
  torch::Tensor input;   // 1 x kGlobalInputs x G x G
  torch::Tensor target;  // 1 x 1 x G x G normalised residual (if GT)
  torch::Tensor weight;  // 1 x 1 x G x G (if GT)
  double scale = 1, offset_x = 0, offset_y = 0;
};
GlobalInputs MakeGlobalInputs(const StereoNets& model, const PairData& pair);

// Runs the global net and returns its outputs: `low_res` (1 x (1 + Cg) x G x
// G) and, sampled at the full-res pixels of the region [x0, x0 + w) x [y0,
// y0 + h), a (1 + Cg) x h x w map.
torch::Tensor RunGlobal(const StereoNets& model, const GlobalInputs& in);
torch::Tensor GlobalOverRegion(const GlobalInputs& in,
                               const torch::Tensor& low_res, int x0, int y0,
                               int w, int h);

// Where n is sampled for the region's pixels at noisy residual y
// (1 x H x W): x + x_c + e * y * scale, as (qx, qy), each H x W.
std::pair<torch::Tensor, torch::Tensor> SamplePoints(const StereoNets& model,
                                                     const RegionTensors& r,
                                                     const torch::Tensor& y);

// Diffusion-net input for the region at noisy residual y (1 x H x W).
torch::Tensor DiffusionInput(const StereoNets& model, const RegionTensors& r,
                             const torch::Tensor& y);

// A whole pair as tensors (#C x H x W of m; image_n 1 x 3 x Hn x Wn).
struct FullTensors {
  torch::Tensor image_m, flow, epipolar, valid, image_n;
  torch::Tensor unmatched;  // from PairData::unmatched (may be undefined)
  torch::Tensor flow_o, step_o, seen_o, grey_o;  // as in RegionTensors
  torch::Tensor grey_n;                          // inference with ZNCC evidence
  torch::Tensor feat_m, feat_n;  // inference with matching evidence
};
FullTensors MakeFull(const PairData& pair);
// Inference: features of both whole images, once per pair.
FullTensors MakeFullWithFeatures(const StereoNets& model, const PairData& pair);

// Crop of a full-size tensor (C x H x W) to [x0, x0+w) x [y0, y0+h), zero
// outside.
torch::Tensor CropPad(const torch::Tensor& full, int x0, int y0, int w, int h);

// The region [x0, x0 + w) x [y0, y0 + h) of a pair, with the global level's
// output over it.
RegionTensors MakeRegion(const FullTensors& full, const GlobalInputs& global,
                         const torch::Tensor& global_low_res, int x0, int y0,
                         int w, int h);
// A sub-rectangle of a region (offset dx, dy in the region's pixels).
RegionTensors SliceRegion(const RegionTensors& r, int dx, int dy, int w, int h);
// Training: features of m's patch and of the window of n that the patch's
// correlations sample at noisy residual y (with gradients).
void PatchFeatures(const StereoNets& model, const FullTensors& full,
                   const torch::Tensor& y, RegionTensors* r);

}  // namespace diffustereo
