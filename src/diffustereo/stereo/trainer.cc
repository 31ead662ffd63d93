// Training steps: random patches, Adam, the EMA and ranks.
#include "diffustereo/stereo/trainer.h"

#include <algorithm>
#include <cmath>
#include <unordered_map>

#include "diffustereo/stereo/distributed.h"
#include "diffustereo/stereo/model_impl.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/interrupt.h"
#include "diffustereo/util/random.h"
#include "diffustereo/util/threads.h"

namespace diffustereo {

int TimeBand(int t, int T) {
  return std::clamp((t - 1) * kTimeBands / std::max(1, T), 0, kTimeBands - 1);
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
    torch::Tensor target, weight;      // 1 x H x W, normalised target
    std::vector<cv::Point> samples;    // pixels with supervision
    std::vector<cv::Point> unmatched;  // ... and no consistent coarse match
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
    const StereoModelConfig& cfg = model->config();
    if (cfg.IsCostNet()) {
      c.full.grey_n = GreyImage(c.full.image_n);
      c.target = MatTensor(pair->gt_residual);  // pixels
    } else {
      c.global = MakeGlobalInputs(NetsOf(*model), *pair);
      const double limit = cfg.max_residual_px / cfg.residual_scale_px;
      c.target = MatTensor(pair->gt_residual)
                     .div(cfg.residual_scale_px)
                     .clamp(-limit, limit);
    }
    cv::Mat w;
    pair->gt_weight.convertTo(w, CV_32F, 1.0 / 255);
    if (cfg.IsCostNet() && !pair->unmatched.empty()) {
      cv::Mat u;
      pair->unmatched.convertTo(u, CV_32F, options.unmatched_weight / 255.0);
      w = w.mul(1 + u);
      cv::findNonZero(pair->unmatched & pair->gt_weight, c.unmatched);
    }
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
  // costnet: cross-entropy of the label logits against the ground-truth
  // residual split between its two nearest labels; half the patches centre
  // on a pixel without a consistent coarse match.
  Batch ForwardCostNet(const StereoNets& m,
                       const std::vector<const PairData*>& pairs, uint64_t seed,
                       int batch) {
    const int P = options.patch;
    const StereoModelConfig& cfg = m.config;
    const int labels = cfg.NumOffsets();
    Random rng(seed);
    std::vector<torch::Tensor> inputs, targets, weights;
    Batch out;
    for (int b = 0; b < batch; ++b) {
      const PairData* pair = pairs[rng.Index(static_cast<int>(pairs.size()))];
      Cache& c = Get(pair);
      const std::vector<cv::Point>& from =
          !c.unmatched.empty() && rng.Bernoulli(0.5) ? c.unmatched : c.samples;
      const cv::Point centre = from[rng.Index(static_cast<int>(from.size()))];
      const int W = pair->valid.cols, H = pair->valid.rows;
      const int x0 = std::clamp(centre.x - P / 2, 0, std::max(0, W - P));
      const int y0 = std::clamp(centre.y - P / 2, 0, std::max(0, H - P));
      const RegionTensors region =
          MakeRegion(c.full, c.global, torch::Tensor(), x0, y0, P, P);
      {
        torch::NoGradGuard no_grad;
        inputs.push_back(CostNetInput(m, region));
      }
      targets.push_back(CropPad(c.target, x0, y0, P, P));
      weights.push_back(CropPad(c.weight, x0, y0, P, P));
      out.times.push_back(1);
    }
    const torch::Tensor logp =
        torch::log_softmax(CostNetLogits(m, torch::stack(inputs)), 1);
    // Label coordinate of the target; outside the labels: no loss.
    const torch::Tensor u =
        torch::stack(targets) / cfg.cost_step_px + cfg.cost_radius;
    const torch::Tensor inside =
        ((u >= 0) & (u <= labels - 1)).to(torch::kFloat);
    const torch::Tensor uc = u.clamp(0, labels - 1);
    const torch::Tensor lo = uc.floor().clamp(0, labels - 2);
    const torch::Tensor frac = uc - lo;
    const torch::Tensor li = lo.to(torch::kLong);
    const torch::Tensor nll =
        -((1 - frac) * logp.gather(1, li) + frac * logp.gather(1, li + 1));
    const torch::Tensor weight = torch::stack(weights) * inside;
    const torch::Tensor err = nll * weight;
    out.patch_loss = err.sum({1, 2, 3}) / weight.sum({1, 2, 3}).clamp_min(1.0);
    out.loss = err.sum() / weight.sum().clamp_min(1.0);
    return out;
  }

  Batch Forward(const StereoNets& m, const std::vector<const PairData*>& pairs,
                uint64_t seed, int batch, int band) {
    if (m.config.IsCostNet()) return ForwardCostNet(m, pairs, seed, batch);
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
    const auto a = NetsOf(model).NamedParameters();
    const auto b = NetsOf(&ema).NamedParameters();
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
  if (!(global_weight >= 0 && hard_weight >= 0 && hard_threshold_px >= 0 &&
        unmatched_weight >= 0))
    Fail("train: loss weights and the hard-pixel threshold must be >= 0");
  if (num_threads < 0) Fail("train: threads must not be negative");
}

StereoTrainer::StereoTrainer(StereoModel* model, const TrainOptions& options)
    : impl_(std::make_unique<Impl>(model)) {
  options.Check();
  impl_->options = options;
  std::vector<torch::Tensor> params;
  for (auto& p : NetsOf(model).NamedParameters()) params.push_back(p.second);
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
  const auto params = NetsOf(*impl_->model).NamedParameters();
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
        impl_->Forward(NetsOf(*impl_->model), pairs,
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
  for (const auto& [name, p] : NetsOf(*impl_->model).NamedParameters())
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
      const Impl::Batch b = impl_->Forward(NetsOf(impl_->ema), pairs,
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
