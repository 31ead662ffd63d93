// Tiled inference of the reverse process, and training steps.
#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <unordered_map>

#include "diffustereo/stereo/model_impl.h"
#include "diffustereo/synth/random.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/interrupt.h"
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
  r.global = GlobalOverRegion(global, global_low_res, x0, y0, w, h);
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
  const FullTensors full = MakeFull(pair);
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
  const FullTensors full = MakeFull(pair);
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

struct StereoTrainer::Impl {
  StereoModel* model;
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
    c.weight = MatTensor(w);
    cv::findNonZero(pair->gt_weight, c.samples);
    if (c.samples.empty()) Fail("train: a pair has no supervised pixels");
    if (cache.size() > 512) cache.clear();  // bounded memory
    return cache.emplace(pair, std::move(c)).first->second;
  }
};

StereoTrainer::StereoTrainer(StereoModel* model, const TrainOptions& options)
    : impl_(std::make_unique<Impl>()) {
  impl_->model = model;
  impl_->options = options;
  std::vector<torch::Tensor> params;
  for (auto& p : model->impl()->NamedParameters()) params.push_back(p.second);
  impl_->adam = std::make_unique<torch::optim::Adam>(
      params, torch::optim::AdamOptions(options.learning_rate));
}

StereoTrainer::~StereoTrainer() = default;

double StereoTrainer::Step(const std::vector<const PairData*>& pairs,
                           uint64_t seed) {
  DS_CHECK(!pairs.empty());
  torch::set_num_threads(NumThreads(impl_->options.num_threads));
  StereoModel::Impl& m = *impl_->model->impl();
  const int P = impl_->options.patch;
  Random rng(seed);
  torch::Generator gen = at::detail::createCPUGenerator(seed);
  const bool noisy = m.config.method == "diffusion";
  std::vector<torch::Tensor> inputs, targets, weights, times;
  torch::Tensor global_loss = torch::zeros({});
  int global_terms = 0;
  // One global forward per distinct pair in the batch.
  std::unordered_map<uint64_t, torch::Tensor> global_out;
  for (int b = 0; b < impl_->options.batch; ++b) {
    const PairData* pair = pairs[rng.Index(static_cast<int>(pairs.size()))];
    Impl::Cache& c = impl_->Get(pair);
    const cv::Point centre =
        c.samples[rng.Index(static_cast<int>(c.samples.size()))];
    const int W = pair->valid.cols, H = pair->valid.rows;
    const int x0 = std::clamp(centre.x - P / 2, 0, std::max(0, W - P));
    const int y0 = std::clamp(centre.y - P / 2, 0, std::max(0, H - P));
    auto found = global_out.find(pair->serial);
    if (found == global_out.end()) {
      const torch::Tensor out = RunGlobal(m, c.global);
      const torch::Tensor& gw = c.global.weight;
      if (gw.sum().item<float>() > 0) {
        global_loss =
            global_loss +
            ((out.narrow(1, 0, 1) - c.global.target).abs() * gw).sum() /
                gw.sum();
        ++global_terms;
      }
      found = global_out.emplace(pair->serial, out).first;
    }
    const RegionTensors region =
        MakeRegion(c.full, c.global, found->second, x0, y0, P, P);
    const int t = 1 + rng.Index(m.config.T);
    const double gamma = m.schedule.gamma[t];
    const torch::Tensor target0 = CropPad(c.target, x0, y0, P, P);
    const torch::Tensor w = CropPad(c.weight, x0, y0, P, P);
    torch::Tensor yt = (1 - gamma) * target0;
    if (noisy) yt = yt + std::sqrt(gamma) * torch::randn({1, P, P}, gen);
    inputs.push_back(DiffusionInput(m, region, yt));
    targets.push_back(target0);
    weights.push_back(w);
    times.push_back(torch::full({1}, static_cast<float>(t) / m.config.T));
  }
  const torch::Tensor temb = m.time->forward(torch::cat(times));
  const torch::Tensor pred =
      m.diffusion->forward(torch::stack(inputs), temb).first;
  const torch::Tensor target = torch::stack(targets),
                      weight = torch::stack(weights);
  const torch::Tensor diffusion_loss =
      ((pred - target).abs() * weight).sum() / weight.sum().clamp_min(1.0);
  torch::Tensor loss = diffusion_loss;
  if (global_terms > 0)
    loss = loss + impl_->options.global_weight * global_loss / global_terms;
  impl_->adam->zero_grad();
  loss.backward();
  impl_->adam->step();
  return loss.item<double>();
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
