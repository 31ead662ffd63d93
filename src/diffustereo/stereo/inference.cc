// Tiled inference of the reverse process.
#include "diffustereo/stereo/inference.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "diffustereo/stereo/inference_testing.h"
#include "diffustereo/stereo/model_impl.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/interrupt.h"
#include "diffustereo/util/random.h"
#include "diffustereo/util/threads.h"

namespace diffustereo {

namespace {

// Tiling of the valid area: cores of `core` pixels (multiples of the UNet's
// stride) with `margin` of context on each side. A tile's output is used on
// its core only; since margin >= the receptive radius, tiles reproduce the
// whole-image result exactly.
struct Tiling {
  int x0 = 0, y0 = 0, width = 0, height = 0;  // region (with margins)
  int margin = 0, core_w = 0, core_h = 0, nx = 1, ny = 1;
};

int RoundUp(int v, int q) { return (v + q - 1) / q * q; }

Tiling MakeTiling(const StereoModel& model, const PairData& pair, int tile) {
  const int q = 1 << (model.config().levels - 1);
  Tiling t;
  t.margin = RoundUp(model.ReceptiveRadius(), q);
  const cv::Rect box = cv::boundingRect(pair.valid);
  DS_CHECK(box.area() > 0);
  const int bw = RoundUp(box.width, q), bh = RoundUp(box.height, q);
  auto split = [&](int extent, int* n, int* core) {
    if (tile <= 0) {
      *n = 1;
      *core = extent;
      return;
    }
    const int max_core = std::max(q, (tile - 2 * t.margin) / q * q);
    *n = (extent + max_core - 1) / max_core;
    *core = RoundUp((extent + *n - 1) / *n, q);
  };
  split(bw, &t.nx, &t.core_w);
  split(bh, &t.ny, &t.core_h);
  t.x0 = box.x - t.margin;
  t.y0 = box.y - t.margin;
  t.width = t.nx * t.core_w + 2 * t.margin;
  t.height = t.ny * t.core_h + 2 * t.margin;
  return t;
}

// Estimate of y_0 over the region (1 x H x W) at noisy y (1 x H x W), time t.
torch::Tensor TiledY0(const StereoNets& m, const RegionTensors& region,
                      const Tiling& tiling, const torch::Tensor& y, int t) {
  using torch::indexing::Slice;
  torch::Tensor y0 = torch::zeros_like(y);
  const torch::Tensor temb =
      m.time->forward(torch::full({1}, static_cast<float>(t) / m.config.T));
  const int tw = tiling.core_w + 2 * tiling.margin;
  const int th = tiling.core_h + 2 * tiling.margin;
  for (int j = 0; j < tiling.ny; ++j) {
    for (int i = 0; i < tiling.nx; ++i) {
      const int dx = i * tiling.core_w, dy = j * tiling.core_h;
      const RegionTensors tile = SliceRegion(region, dx, dy, tw, th);
      const torch::Tensor y_tile =
          y.index({Slice(), Slice(dy, dy + th), Slice(dx, dx + tw)});
      // Skip tiles with nothing to refine.
      if (tile.valid.sum().item<float>() == 0) continue;
      const torch::Tensor input = DiffusionInput(m, tile, y_tile).unsqueeze(0);
      const torch::Tensor out = m.diffusion->forward(input, temb).first[0];
      const int mg = tiling.margin;
      y0.index_put_({Slice(), Slice(dy + mg, dy + mg + tiling.core_h),
                     Slice(dx + mg, dx + mg + tiling.core_w)},
                    out.index({Slice(), Slice(mg, mg + tiling.core_h),
                               Slice(mg, mg + tiling.core_w)}));
    }
  }
  const double limit = m.config.max_residual_px / m.config.residual_scale_px;
  return y0.clamp(-limit, limit) * region.valid;
}

cv::Mat RegionToFull(const torch::Tensor& map, const Tiling& t,
                     const cv::Size& size) {
  cv::Mat full = cv::Mat::zeros(size, CV_32F);
  const torch::Tensor c = map[0].contiguous();
  const float* data = c.data_ptr<float>();
  for (int y = 0; y < t.height; ++y) {
    const int fy = t.y0 + y;
    if (fy < 0 || fy >= size.height) continue;
    for (int x = 0; x < t.width; ++x) {
      const int fx = t.x0 + x;
      if (fx < 0 || fx >= size.width) continue;
      full.at<float>(fy, fx) = data[static_cast<size_t>(y) * t.width + x];
    }
  }
  return full;
}

// costnet over the tiled region: (residual px, confidence), 2 x H x W.
torch::Tensor TiledCostNet(const StereoNets& m, const RegionTensors& region,
                           const Tiling& tiling) {
  using torch::indexing::Slice;
  torch::Tensor out = torch::zeros({2, region.height, region.width});
  const int tw = tiling.core_w + 2 * tiling.margin;
  const int th = tiling.core_h + 2 * tiling.margin;
  const int mg = tiling.margin;
  for (int j = 0; j < tiling.ny; ++j) {
    for (int i = 0; i < tiling.nx; ++i) {
      ThrowIfInterrupted();
      const int dx = i * tiling.core_w, dy = j * tiling.core_h;
      const RegionTensors tile = SliceRegion(region, dx, dy, tw, th);
      if (tile.valid.sum().item<float>() == 0) continue;
      const torch::Tensor logits =
          CostNetLogits(m, CostNetInput(m, tile).unsqueeze(0))[0];
      const auto [residual, confidence] = DecodeCostNet(m.config, logits);
      const torch::Tensor both = torch::cat({residual, confidence}, 0);
      out.index_put_({Slice(), Slice(dy + mg, dy + mg + tiling.core_h),
                      Slice(dx + mg, dx + mg + tiling.core_w)},
                     both.index({Slice(), Slice(mg, mg + tiling.core_h),
                                 Slice(mg, mg + tiling.core_w)}));
    }
  }
  return out * region.valid;
}

PairRefinement RefineWithCostNet(const StereoModel& model, const PairData& pair,
                                 const InferenceOptions& options) {
  const StereoNets& m = NetsOf(model);
  const Tiling tiling = MakeTiling(model, pair, options.tile);
  const FullTensors full = MakeFullWithFeatures(m, pair);
  const RegionTensors region =
      MakeRegion(full, GlobalInputs{}, torch::Tensor(), tiling.x0, tiling.y0,
                 tiling.width, tiling.height);
  const torch::Tensor out = TiledCostNet(m, region, tiling);
  cv::Mat residual =
      RegionToFull(out.narrow(0, 0, 1), tiling, pair.valid.size());
  const cv::Mat confidence =
      RegionToFull(out.narrow(0, 1, 1), tiling, pair.valid.size());
  residual.setTo(0, confidence < options.min_confidence);
  PairRefinement r = FinishRefinement(pair, residual);
  r.confidence = confidence;
  if (options.on_step) options.on_step(1, 1);
  return r;
}

}  // namespace

void InferenceOptions::Check(int T) const {
  if (T > 0 && (steps < 1 || steps > T))
    Fail("stereo: --steps must be within 1..{} (the model's T), got {}", T,
         steps);
  if (!(min_confidence >= 0 && min_confidence <= 1))
    Fail("stereo: --min-confidence must be within [0, 1], got {}",
         min_confidence);
  if (tile != 0 && tile < 32)
    Fail("stereo: tile must be 0 or >= 32, got {}", tile);
}

cv::Mat PredictY0(const StereoModel& model, const PairData& pair,
                  const cv::Mat& y_t, int t, int tile) {
  torch::NoGradGuard no_grad;
  const StereoNets& m = NetsOf(model);
  const Tiling tiling = MakeTiling(model, pair, tile);
  const FullTensors full = MakeFullWithFeatures(m, pair);
  const GlobalInputs global = MakeGlobalInputs(m, pair);
  const RegionTensors region =
      MakeRegion(full, global, RunGlobal(m, global), tiling.x0, tiling.y0,
                 tiling.width, tiling.height);
  const torch::Tensor y = CropPad(MatTensor(y_t), tiling.x0, tiling.y0,
                                  tiling.width, tiling.height);
  return RegionToFull(TiledY0(m, region, tiling, y, t), tiling,
                      pair.valid.size());
}

PairRefinement RefineWithModel(const StereoModel& model, const PairData& pair,
                               const InferenceOptions& options) {
  // A costnet takes no reverse steps.
  options.Check(model.config().IsCostNet() ? 0 : model.config().T);
  if (cv::countNonZero(pair.valid) == 0)
    return FinishRefinement(pair, cv::Mat::zeros(pair.valid.size(), CV_32F));
  torch::NoGradGuard no_grad;
  torch::set_num_threads(NumThreads(options.num_threads));
  if (model.config().IsCostNet())
    return RefineWithCostNet(model, pair, options);
  const StereoNets& m = NetsOf(model);
  const Tiling tiling = MakeTiling(model, pair, options.tile);
  const FullTensors full = MakeFullWithFeatures(m, pair);
  const GlobalInputs global = MakeGlobalInputs(m, pair);
  const RegionTensors region =
      MakeRegion(full, global, RunGlobal(m, global), tiling.x0, tiling.y0,
                 tiling.width, tiling.height);
  torch::Generator gen = at::detail::createCPUGenerator(options.seed);
  const bool noisy = m.config.method == "diffusion";
  torch::Tensor y = noisy ? torch::randn({1, tiling.height, tiling.width}, gen)
                          : torch::zeros({1, tiling.height, tiling.width});
  const std::vector<int> seq = m.schedule.StepSequence(options.steps);
  torch::Tensor y0;
  for (size_t k = 0; k + 1 < seq.size(); ++k) {
    ThrowIfInterrupted();
    const int t = seq[k], s = seq[k + 1];
    y0 = TiledY0(m, region, tiling, y, t);
    if (noisy && options.deterministic) {
      // DDIM: keep the noise the estimate implies, at the level of s.
      const double gt = m.schedule.gamma[t], gs = m.schedule.gamma[s];
      const torch::Tensor eps = (y - (1 - gt) * y0) / std::sqrt(gt);
      y = (1 - gs) * y0 + std::sqrt(gs) * eps;
    } else {
      const DiffusionSchedule::Step p = m.schedule.Posterior(t, s);
      y = p.coef_y0 * y0 + p.coef_yt * y;
      if (noisy && p.variance > 0)
        y = y + std::sqrt(p.variance) *
                    torch::randn({1, tiling.height, tiling.width}, gen);
    }
    if (options.on_step)
      options.on_step(static_cast<int>(k) + 1,
                      static_cast<int>(seq.size()) - 1);
  }
  const cv::Mat residual =
      RegionToFull(y * m.config.residual_scale_px, tiling, pair.valid.size());
  return FinishRefinement(pair, residual);
}

}  // namespace diffustereo
