// Tiled inference of the reverse process, and training steps.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <opencv2/imgproc.hpp>
#include <unordered_map>

#include "diffustereo/stereo/distributed.h"
#include "diffustereo/stereo/model_impl.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/interrupt.h"
#include "diffustereo/util/random.h"
#include "diffustereo/util/threads.h"

namespace diffustereo {

namespace {

// Crop of a full-size tensor (C x H x W) to [x0, x0+w) x [y0, y0+h), zero
// outside.
torch::Tensor CropPad(const torch::Tensor& full, int x0, int y0, int w, int h) {
  const int64_t H = full.size(1), W = full.size(2);
  torch::Tensor out = torch::zeros({full.size(0), h, w}, full.options());
  const int sx0 = std::max(0, x0), sy0 = std::max(0, y0);
  const int sx1 = std::min<int>(W, x0 + w), sy1 = std::min<int>(H, y0 + h);
  if (sx1 > sx0 && sy1 > sy0)
    out.index_put_(
        {torch::indexing::Slice(), torch::indexing::Slice(sy0 - y0, sy1 - y0),
         torch::indexing::Slice(sx0 - x0, sx1 - x0)},
        full.index({torch::indexing::Slice(), torch::indexing::Slice(sy0, sy1),
                    torch::indexing::Slice(sx0, sx1)}));
  return out;
}

struct FullTensors {
  torch::Tensor image_m, flow, epipolar, valid, image_n;
  torch::Tensor grey_n;          // inference with ZNCC evidence
  torch::Tensor feat_m, feat_n;  // inference with matching evidence
};

FullTensors MakeFull(const PairData& pair) {
  FullTensors f;
  f.image_m = ImageTensor(pair.image_m);
  f.flow = MatTensor(pair.flow);
  f.epipolar = MatTensor(pair.epipolar);
  cv::Mat v;
  pair.valid.convertTo(v, CV_32F, 1.0 / 255);
  f.valid = MatTensor(v);
  f.image_n = ImageTensor(pair.image_n).unsqueeze(0);
  return f;
}

// Inference: features of both whole images, once per pair.
FullTensors MakeFullWithFeatures(const StereoModel::Impl& model,
                                 const PairData& pair) {
  FullTensors f = MakeFull(pair);
  if (model.features) {
    f.feat_m = ImageFeatures(model, f.image_m);
    f.feat_n = ImageFeatures(model, f.image_n[0]).unsqueeze(0);
  }
  if (model.config.zncc_window > 0) f.grey_n = GreyImage(f.image_n);
  return f;
}

// Training: features of m's patch and of the window of n that the patch's
// correlations sample at noisy residual y (with gradients).
void PatchFeatures(const StereoModel::Impl& model, const FullTensors& full,
                   const torch::Tensor& y, RegionTensors* r) {
  const int R = FeatureNetImpl::kRadius;
  const int P = r->width, Q = r->height;
  r->feat_m = ImageFeatures(model, CropPad(full.image_m, r->x0 - R, r->y0 - R,
                                           P + 2 * R, Q + 2 * R))
                  .narrow(1, R, Q)
                  .narrow(2, R, P);
  const auto [qx, qy] = SamplePoints(model, *r, y);
  double reach = 0;
  for (double o : CorrelationOffsets(model.config))
    reach = std::max(reach, std::abs(o));
  const int64_t wn = full.image_n.size(3), hn = full.image_n.size(2);
  // Samples outside n read zeros: the window need not extend past n's
  // border by more than the feature net's radius.
  auto span = [&](const torch::Tensor& q, int64_t size, int* lo, int* hi) {
    const double a = q.min().item<double>() - reach,
                 b = q.max().item<double>() + reach;
    const double lo_limit = -R - 1.0, hi_limit = size + R + 1.0;
    *lo = static_cast<int>(
        std::clamp(std::floor(a) - R - 1, lo_limit, hi_limit - 4));
    *hi =
        static_cast<int>(std::clamp(std::ceil(b) + R + 2, *lo + 4.0, hi_limit));
  };
  int x0, x1, y0, y1;
  span(qx, wn, &x0, &x1);
  span(qy, hn, &y0, &y1);
  r->feat_n =
      ImageFeatures(model, CropPad(full.image_n[0], x0, y0, x1 - x0, y1 - y0))
          .unsqueeze(0);
  r->feat_n_x0 = x0;
  r->feat_n_y0 = y0;
}

RegionTensors MakeRegion(const FullTensors& full, const GlobalInputs& global,
                         const torch::Tensor& global_low_res, int x0, int y0,
                         int w, int h) {
  RegionTensors r;
  r.x0 = x0;
  r.y0 = y0;
  r.width = w;
  r.height = h;
  r.image_m = CropPad(full.image_m, x0, y0, w, h);
  r.flow = CropPad(full.flow, x0, y0, w, h);
  r.epipolar = CropPad(full.epipolar, x0, y0, w, h);
  r.valid = CropPad(full.valid, x0, y0, w, h);
  r.image_n = full.image_n;
  r.grey_n = full.grey_n;
  r.global = GlobalOverRegion(global, global_low_res, x0, y0, w, h);
  if (full.feat_m.defined()) {
    r.feat_m = CropPad(full.feat_m, x0, y0, w, h);
    r.feat_n = full.feat_n;
  }
  return r;
}

RegionTensors SliceRegion(const RegionTensors& r, int dx, int dy, int w,
                          int h) {
  using torch::indexing::Slice;
  auto s = [&](const torch::Tensor& t) {
    return t.index({Slice(), Slice(dy, dy + h), Slice(dx, dx + w)});
  };
  RegionTensors out = r;
  out.x0 = r.x0 + dx;
  out.y0 = r.y0 + dy;
  out.width = w;
  out.height = h;
  out.image_m = s(r.image_m);
  out.flow = s(r.flow);
  out.epipolar = s(r.epipolar);
  out.valid = s(r.valid);
  out.global = s(r.global);
  if (r.feat_m.defined()) out.feat_m = s(r.feat_m);
  return out;
}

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
torch::Tensor TiledY0(const StereoModel::Impl& m, const RegionTensors& region,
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

}  // namespace

void InferenceOptions::Check(int T) const {
  if (steps < 1 || steps > T)
    Fail("stereo: --steps must be within 1..{} (the model's T), got {}", T,
         steps);
  if (tile != 0 && tile < 32)
    Fail("stereo: tile must be 0 or >= 32, got {}", tile);
}

cv::Mat PredictY0(const StereoModel& model, const PairData& pair,
                  const cv::Mat& y_t, int t, int tile) {
  torch::NoGradGuard no_grad;
  const StereoModel::Impl& m = *model.impl();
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
  options.Check(model.config().T);
  if (cv::countNonZero(pair.valid) == 0)
    return FinishRefinement(pair, cv::Mat::zeros(pair.valid.size(), CV_32F));
  torch::NoGradGuard no_grad;
  torch::set_num_threads(NumThreads(options.num_threads));
  const StereoModel::Impl& m = *model.impl();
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

// ---------------------------------------------------------------- training

int TimeBand(int t, int T) {
  return std::clamp((t - 1) * kTimeBands / std::max(1, T), 0, kTimeBands - 1);
}

void CopyWeights(const StereoModel& from, StereoModel* to) {
  torch::NoGradGuard no_grad;
  const auto a = from.impl()->NamedParameters();
  const auto b = to->impl()->NamedParameters();
  DS_CHECK(a.size() == b.size());
  for (size_t i = 0; i < a.size(); ++i) b[i].second.copy_(a[i].second);
}

double WeightDistance(const StereoModel& a, const StereoModel& b,
                      bool largest) {
  torch::NoGradGuard no_grad;
  const auto pa = a.impl()->NamedParameters();
  const auto pb = b.impl()->NamedParameters();
  DS_CHECK(pa.size() == pb.size());
  double sum = 0, max = 0;
  for (size_t i = 0; i < pa.size(); ++i) {
    const torch::Tensor d = (pa[i].second - pb[i].second).abs();
    sum += d.sum().item<double>();
    max = std::max(max, d.max().item<double>());
  }
  return largest ? max : sum;
}

std::vector<double> CorrelationOffsetsPx(const StereoModelConfig& config) {
  return CorrelationOffsets(config);
}

std::vector<cv::Mat> CorrelationMaps(const StereoModel& model,
                                     const PairData& pair,
                                     const cv::Mat& residual_px) {
  const StereoModel::Impl& m = *model.impl();
  if (!m.features && m.config.zncc_window == 0) return {};
  DS_CHECK(residual_px.type() == CV_32F &&
           residual_px.size() == pair.valid.size());
  torch::NoGradGuard no_grad;
  const FullTensors full = MakeFullWithFeatures(m, pair);
  RegionTensors r;
  r.width = pair.valid.cols;
  r.height = pair.valid.rows;
  r.flow = full.flow;
  r.epipolar = full.epipolar;
  r.image_m = full.image_m;
  r.image_n = full.image_n;
  r.grey_n = full.grey_n;
  r.feat_m = full.feat_m;
  r.feat_n = full.feat_n;
  const torch::Tensor y = MatTensor(residual_px) / m.config.residual_scale_px;
  const auto [qx, qy] = SamplePoints(m, r, y);
  std::vector<torch::Tensor> parts;
  if (m.features) parts.push_back(Correlation(m, r, qx, qy));
  if (m.config.zncc_window > 0) parts.push_back(Zncc(m, r, qx, qy));
  const torch::Tensor c = (torch::cat(parts, 0) * full.valid).contiguous();
  std::vector<cv::Mat> out;
  for (int64_t k = 0; k < c.size(0); ++k) {
    cv::Mat map(r.height, r.width, CV_32F);
    std::memcpy(map.data, c[k].data_ptr<float>(),
                sizeof(float) * r.width * r.height);
    out.push_back(map);
  }
  return out;
}

struct StereoTrainer::Impl {
  StereoModel* model;
  StereoModel ema;
  int64_t ema_updates = 0;
  TrainOptions options;
  std::unique_ptr<torch::optim::Adam> adam;
  struct Cache {
    uint64_t serial = 0;
    FullTensors full;
    GlobalInputs global;
    torch::Tensor target, weight;    // 1 x H x W, normalised target
    std::vector<cv::Point> samples;  // pixels with supervision
  };
  std::unordered_map<const PairData*, Cache> cache;

  explicit Impl(StereoModel* m)
      : model(m), ema(StereoModel::Create(m->config(), 0)) {
    CopyWeights(*m, &ema);
  }

  Cache& Get(const PairData* pair) {
    auto it = cache.find(pair);
    if (it != cache.end() && it->second.serial == pair->serial)
      return it->second;
    if (it != cache.end()) cache.erase(it);  // the slot holds a new pair
    if (pair->gt_residual.empty() || pair->gt_weight.empty())
      Fail("train: a pair has no ground truth");
    Cache c;
    c.serial = pair->serial;
    c.full = MakeFull(*pair);
    c.global = MakeGlobalInputs(*model->impl(), *pair);
    const StereoModelConfig& cfg = model->config();
    const double limit = cfg.max_residual_px / cfg.residual_scale_px;
    c.target = MatTensor(pair->gt_residual)
                   .div(cfg.residual_scale_px)
                   .clamp(-limit, limit);
    cv::Mat w;
    pair->gt_weight.convertTo(w, CV_32F, 1.0 / 255);
    if (options.hard_weight > 0) {
      cv::Mat hard = cv::abs(pair->gt_residual) > options.hard_threshold_px;
      hard.convertTo(hard, CV_32F, options.hard_weight / 255.0);
      w = w.mul(1 + hard);
    }
    c.weight = MatTensor(w);
    cv::findNonZero(pair->gt_weight, c.samples);
    if (c.samples.empty()) Fail("train: a pair has no supervised pixels");
    if (cache.size() > 512) cache.clear();  // bounded memory
    return cache.emplace(pair, std::move(c)).first->second;
  }

  struct Batch {
    torch::Tensor loss;        // L_d + lambda L_g (scalar)
    torch::Tensor patch_loss;  // #B: L1 per patch
    std::vector<int> times;    // #B
  };

  // The losses of `batch` random patches under the networks of `m`; with
  // `band` >= 0 every t is drawn from that time band.
  Batch Forward(const StereoModel::Impl& m,
                const std::vector<const PairData*>& pairs, uint64_t seed,
                int batch, int band) {
    const int P = options.patch;
    Random rng(seed);
    torch::Generator gen = at::detail::createCPUGenerator(seed);
    const bool noisy = m.config.method == "diffusion";
    std::vector<torch::Tensor> inputs, targets, weights, times;
    Batch out;
    torch::Tensor global_loss = torch::zeros({});
    int global_terms = 0;
    // One global forward per distinct pair in the batch.
    std::unordered_map<uint64_t, torch::Tensor> global_out;
    for (int b = 0; b < batch; ++b) {
      const PairData* pair = pairs[rng.Index(static_cast<int>(pairs.size()))];
      Cache& c = Get(pair);
      const cv::Point centre =
          c.samples[rng.Index(static_cast<int>(c.samples.size()))];
      const int W = pair->valid.cols, H = pair->valid.rows;
      const int x0 = std::clamp(centre.x - P / 2, 0, std::max(0, W - P));
      const int y0 = std::clamp(centre.y - P / 2, 0, std::max(0, H - P));
      auto found = global_out.find(pair->serial);
      if (found == global_out.end()) {
        const torch::Tensor g = RunGlobal(m, c.global);
        const torch::Tensor& gw = c.global.weight;
        if (gw.sum().item<float>() > 0) {
          global_loss =
              global_loss +
              ((g.narrow(1, 0, 1) - c.global.target).abs() * gw).sum() /
                  gw.sum();
          ++global_terms;
        }
        found = global_out.emplace(pair->serial, g).first;
      }
      RegionTensors region =
          MakeRegion(c.full, c.global, found->second, x0, y0, P, P);
      const int T = m.config.T;
      int t = 1 + rng.Index(T);
      if (band >= 0) {
        const int lo = 1 + (band * T + kTimeBands - 1) / kTimeBands;
        const int hi = std::max(lo, ((band + 1) * T) / kTimeBands);
        t = lo + rng.Index(hi - lo + 1);
      }
      const double gamma = m.schedule.gamma[t];
      const torch::Tensor target0 = CropPad(c.target, x0, y0, P, P);
      const torch::Tensor w = CropPad(c.weight, x0, y0, P, P);
      torch::Tensor yt = (1 - gamma) * target0;
      if (noisy) yt = yt + std::sqrt(gamma) * torch::randn({1, P, P}, gen);
      if (m.features) PatchFeatures(m, c.full, yt, &region);
      inputs.push_back(DiffusionInput(m, region, yt));
      targets.push_back(target0);
      weights.push_back(w);
      times.push_back(torch::full({1}, static_cast<float>(t) / T));
      out.times.push_back(t);
    }
    const torch::Tensor temb = m.time->forward(torch::cat(times));
    const torch::Tensor pred =
        m.diffusion->forward(torch::stack(inputs), temb).first;
    const torch::Tensor target = torch::stack(targets),
                        weight = torch::stack(weights);
    const torch::Tensor err = (pred - target).abs() * weight;
    out.patch_loss = err.sum({1, 2, 3}) / weight.sum({1, 2, 3}).clamp_min(1.0);
    out.loss = err.sum() / weight.sum().clamp_min(1.0);
    if (global_terms > 0)
      out.loss = out.loss + options.global_weight * global_loss / global_terms;
    return out;
  }

  void UpdateEma() {
    torch::NoGradGuard no_grad;
    ++ema_updates;
    const double d =
        std::min(options.ema_decay, (1.0 + ema_updates) / (10.0 + ema_updates));
    const auto a = model->impl()->NamedParameters();
    const auto b = ema.impl()->NamedParameters();
    for (size_t i = 0; i < a.size(); ++i)
      b[i].second.mul_(d).add_(a[i].second, 1.0 - d);
  }
};

void TrainOptions::Check() const {
  if (patch < 16) Fail("train: patch must be >= 16 pixels, got {}", patch);
  if (batch < 1 || accumulate < 1)
    Fail("train: batch and accumulate must be positive");
  if (!(learning_rate > 0)) Fail("train: learning rate must be positive");
  if (warmup_steps < 0 || total_steps < 0)
    Fail("train: warm-up and total steps must not be negative");
  if (!(final_lr_fraction >= 0 && final_lr_fraction <= 1))
    Fail("train: final learning-rate fraction must be within [0, 1]");
  if (!(ema_decay >= 0 && ema_decay < 1))
    Fail("train: EMA decay must be within [0, 1), got {}", ema_decay);
  if (!(global_weight >= 0 && hard_weight >= 0 && hard_threshold_px >= 0))
    Fail("train: loss weights and the hard-pixel threshold must be >= 0");
  if (num_threads < 0) Fail("train: threads must not be negative");
}

StereoTrainer::StereoTrainer(StereoModel* model, const TrainOptions& options)
    : impl_(std::make_unique<Impl>(model)) {
  options.Check();
  impl_->options = options;
  std::vector<torch::Tensor> params;
  for (auto& p : model->impl()->NamedParameters()) params.push_back(p.second);
  impl_->adam = std::make_unique<torch::optim::Adam>(
      params, torch::optim::AdamOptions(options.learning_rate));
}

StereoTrainer::~StereoTrainer() = default;

double StereoTrainer::LearningRate(int64_t step) const {
  const TrainOptions& o = impl_->options;
  const double peak = o.learning_rate;
  if (o.warmup_steps > 0 && step < o.warmup_steps)
    return peak * (step + 1.0) / o.warmup_steps;
  if (o.total_steps <= o.warmup_steps) return peak;
  const double progress =
      std::clamp(static_cast<double>(step - o.warmup_steps) /
                     (o.total_steps - o.warmup_steps),
                 0.0, 1.0);
  const double low = o.final_lr_fraction;
  return peak * (low + (1 - low) * 0.5 * (1 + std::cos(M_PI * progress)));
}

const StereoModel& StereoTrainer::ema() const { return impl_->ema; }

void StereoTrainer::SetEma(const StereoModel& weights) {
  CopyWeights(weights, &impl_->ema);
  impl_->ema_updates = 1000000;  // resumed: the full decay
}

namespace {

// The seed of micro-batch `shard` of a step: shard 0 keeps the step's seed.
uint64_t ShardSeed(uint64_t seed, int shard) {
  return shard == 0 ? seed : seed ^ (0x9E3779B97F4A7C15ull * (shard + 1));
}

}  // namespace

// Sums the gradients (and the step's statistics in `stats`) over the ranks
// and divides the gradients by the number of ranks.
void StereoTrainer::AverageOverRanks(std::vector<float>* stats, int64_t step) {
  const auto params = impl_->model->impl()->NamedParameters();
  std::vector<float> buffer;
  for (const auto& [name, p] : params)
    buffer.insert(buffer.end(), p.numel(), 0.0f);
  int64_t at = 0;
  for (auto& [name, p] : params) {
    if (p.grad().defined())
      std::memcpy(buffer.data() + at, p.grad().contiguous().data_ptr<float>(),
                  sizeof(float) * p.numel());
    at += p.numel();
  }
  buffer.insert(buffer.end(), stats->begin(), stats->end());
  impl_->options.group->AllReduceSum(&buffer, step);
  const float world = static_cast<float>(impl_->options.group->world_size());
  at = 0;
  torch::NoGradGuard no_grad;
  for (auto& [name, p] : params) {
    const torch::Tensor sum =
        torch::from_blob(buffer.data() + at, p.sizes(), torch::kFloat) / world;
    if (p.grad().defined())
      p.mutable_grad().copy_(sum);
    else
      p.mutable_grad() = sum.clone();
    at += p.numel();
  }
  std::copy(buffer.begin() + at, buffer.end(), stats->begin());
}

TrainStepResult StereoTrainer::Step(const std::vector<const PairData*>& pairs,
                                    uint64_t seed, int64_t step) {
  DS_CHECK(!pairs.empty());
  const TrainOptions& o = impl_->options;
  torch::set_num_threads(NumThreads(o.num_threads));
  const double lr = LearningRate(step);
  for (auto& group : impl_->adam->param_groups())
    static_cast<torch::optim::AdamOptions&>(group.options()).lr(lr);
  const int rank = o.group ? o.group->rank() : 0;
  const int world = o.group ? o.group->world_size() : 1;
  const int accumulate = std::max(1, o.accumulate);
  impl_->adam->zero_grad();
  // Loss, then per time band the patch-loss sum and count, then the stop flag.
  std::vector<float> stats(2 + 2 * kTimeBands, 0.0f);
  const int T = impl_->model->config().T;
  for (int i = 0; i < accumulate; ++i) {
    Impl::Batch batch =
        impl_->Forward(*impl_->model->impl(), pairs,
                       ShardSeed(seed, rank * accumulate + i), o.batch, -1);
    (batch.loss / accumulate).backward();
    stats[0] += batch.loss.item<float>() / accumulate;
    for (size_t b = 0; b < batch.times.size(); ++b) {
      const int k = TimeBand(batch.times[b], T);
      stats[1 + 2 * k] += batch.patch_loss[b].item<float>();
      stats[2 + 2 * k] += 1;
    }
  }
  stats.back() = InterruptRequested() ? 1.0f : 0.0f;
  if (world > 1) {
    AverageOverRanks(&stats, step);
    stats[0] /= world;
  }
  impl_->adam->step();
  impl_->UpdateEma();
  TrainStepResult r;
  r.loss = stats[0];
  for (int k = 0; k < kTimeBands; ++k) {
    r.band_count[k] = static_cast<int>(stats[2 + 2 * k]);
    r.band_loss[k] = r.band_count[k] ? stats[1 + 2 * k] / r.band_count[k] : NAN;
  }
  r.stop_requested = stats.back() > 0;
  return r;
}

double StereoTrainer::WeightChecksum() const {
  torch::NoGradGuard no_grad;
  double sum = 0;
  int64_t i = 0;
  for (const auto& [name, p] : impl_->model->impl()->NamedParameters())
    sum += (p.to(torch::kDouble).abs().sum().item<double>()) * (++i % 7 + 1);
  return sum;
}

std::vector<double> StereoTrainer::ValidationLoss(
    const std::vector<const PairData*>& pairs, uint64_t seed, int patches) {
  DS_CHECK(!pairs.empty() && patches > 0);
  torch::NoGradGuard no_grad;
  torch::set_num_threads(NumThreads(impl_->options.num_threads));
  std::vector<double> out;
  for (int band = 0; band < kTimeBands; ++band) {
    double sum = 0;
    for (int done = 0; done < patches; done += impl_->options.batch) {
      const int n = std::min(impl_->options.batch, patches - done);
      const Impl::Batch b = impl_->Forward(*impl_->ema.impl(), pairs,
                                           seed + 7919 * band + done, n, band);
      sum += b.patch_loss.sum().item<double>();
    }
    out.push_back(sum / patches);
  }
  // The validation pairs are not training pairs: free their cache.
  for (const PairData* p : pairs) impl_->cache.erase(p);
  return out;
}

void StereoTrainer::SaveState(const std::filesystem::path& path) const {
  WriteFileAtomic(path, [&](const std::filesystem::path& tmp) {
    try {
      torch::save(*impl_->adam, tmp.string());
    } catch (const c10::Error& e) {
      Fail("{}: cannot write optimiser state ({})", path.string(),
           e.what_without_backtrace());
    }
  });
}

void StereoTrainer::LoadState(const std::filesystem::path& path) {
  try {
    torch::load(*impl_->adam, path.string());
  } catch (const c10::Error& e) {
    Fail("{}: cannot read optimiser state ({})", path.string(),
         e.what_without_backtrace());
  }
}

}  // namespace diffustereo
