#include "diffustereo/stereo/training.h"

#include <chrono>
#include <cmath>
#include <functional>
#include <limits>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>

#include "diffustereo/coarse/coarse_stage.h"
#include "diffustereo/coarse/visual_hull.h"
#include "diffustereo/geometry/pair_geometry.h"
#include "diffustereo/io/capture.h"
#include "diffustereo/io/image.h"
#include "diffustereo/render/ray_caster.h"
#include "diffustereo/stereo/inference.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/interrupt.h"
#include "diffustereo/util/random.h"

namespace diffustereo {

namespace fs = std::filesystem;

void TrainingOptions::Check() const {
  if (data.empty()) Fail("train: no --data directory");
  if (model_path.empty()) Fail("train: no output model (-o)");
  if (method != "diffusion" && method != "nodiff" && method != "costnet")
    Fail("train: --method must be diffusion, nodiff or costnet, got '{}'",
         method);
  if (method == "costnet" && coarse != "mvs")
    Fail(
        "train: a costnet learns where matching failed: it needs --coarse mvs");
  if (steps < 1) Fail("train: --steps must be positive");
  if (pool < 1 || refresh_every < 1 || checkpoint_every < 1)
    Fail("train: pool, refresh and checkpoint intervals must be positive");
  if (!(min_angle_deg > 0 && max_angle_deg >= min_angle_deg))
    Fail("train: bad pair angle range");
  if (coarse != "mvs" && coarse != "hull")
    Fail("train: --coarse must be mvs or hull, got '{}'", coarse);
  if (validate_every < 1 || validation_pairs < 0 || validation_patches < 1)
    Fail("train: validation intervals and counts must be positive");
  train.Check();
  distributed.Check();
  if (distributed.Enabled() && prepare_only)
    Fail("train: --prepare runs in one process, not with --world-size > 1");
  config.Check();
}

cv::Mat AugmentImage(const cv::Mat& bgr, uint64_t seed) {
  DS_CHECK(bgr.type() == CV_8UC3);
  Random rng(seed);
  const double gain = rng.Uniform(0.75, 1.25), offset = rng.Uniform(-12, 12);
  const double gamma = rng.Uniform(0.8, 1.25);
  cv::Vec3d balance;
  for (int c = 0; c < 3; ++c) balance[c] = gain * rng.Uniform(0.93, 1.07);
  cv::Mat lut(1, 256, CV_8UC3);
  for (int v = 0; v < 256; ++v)
    for (int c = 0; c < 3; ++c)
      lut.at<cv::Vec3b>(0, v)[c] = cv::saturate_cast<uint8_t>(
          255.0 * std::pow(v / 255.0, gamma) * balance[c] + offset);
  cv::Mat out;
  cv::LUT(bgr, lut, out);
  if (rng.Bernoulli(0.5))
    cv::GaussianBlur(out, out, cv::Size(0, 0), rng.Uniform(0.3, 1.0));
  const double sigma = rng.Uniform(0, 3);
  if (sigma > 0.2) {
    cv::Mat noise(out.size(), CV_32FC3);
    cv::RNG cv_rng(rng.Next());
    cv_rng.fill(noise, cv::RNG::NORMAL, 0, sigma);
    cv::Mat f;
    out.convertTo(f, CV_32FC3);
    f += noise;
    f.convertTo(out, CV_8UC3);
  }
  return out;
}

std::vector<fs::path> FindTrainingCaptures(const std::vector<fs::path>& data) {
  std::vector<fs::path> out;
  auto usable = [](const fs::path& d) {
    std::error_code ec;
    return fs::is_regular_file(d / "cameras.json", ec) &&
           fs::is_directory(d / "gt" / "depth", ec);
  };
  for (const fs::path& dir : data) {
    std::error_code ec;
    if (!fs::is_directory(dir, ec))
      Fail("{}: training data directory not found", dir.string());
    if (usable(dir)) {
      out.push_back(dir);
      continue;
    }
    std::vector<fs::path> found;
    for (const auto& e : fs::directory_iterator(dir, ec))
      if (e.is_directory() && usable(e.path())) found.push_back(e.path());
    std::sort(found.begin(), found.end());
    out.insert(out.end(), found.begin(), found.end());
  }
  if (out.empty())
    Fail(
        "train: no captures with ground truth (cameras.json + gt/depth/) in "
        "the --data "
        "directories; make some with `diffustereo synth-set`");
  return out;
}

namespace {

bool IsRingCamera(const Camera& camera) {
  return camera.name.rfind("extra", 0) != 0;
}

// Coarse depth of every view (all cameras, extras included) from the coarse
// mesh of the ring cameras, cached per capture. `unmatched` (optional, mvs):
// the ring views' UnmatchedMask (empty for the extra cameras); a cache
// without them is made again.
std::vector<cv::Mat> CoarseDepths(const Capture& capture, const Rig& rig,
                                  const fs::path& cache,
                                  const TrainingOptions& options,
                                  std::vector<cv::Mat>* unmatched = nullptr) {
  const int n = static_cast<int>(rig.cameras.size());
  std::vector<cv::Mat> depth(n);
  const fs::path dir = cache / options.coarse;
  const fs::path status_dir = cache / (options.coarse + "_unmatched");
  const bool with_status = unmatched && options.coarse == "mvs";
  auto status_path = [&](int i) {
    return status_dir / (rig.cameras[i].name + ".png");
  };
  bool cached = true;
  for (int i = 0; i < n && cached; ++i)
    cached = fs::exists(dir / (rig.cameras[i].name + ".tiff")) &&
             (!with_status || !IsRingCamera(rig.cameras[i]) ||
              fs::exists(status_path(i)));
  if (unmatched) unmatched->assign(n, cv::Mat());
  if (cached) {
    for (int i = 0; i < n; ++i) {
      depth[i] = ReadFloatMap(dir / (rig.cameras[i].name + ".tiff"));
      if (with_status && IsRingCamera(rig.cameras[i]))
        (*unmatched)[i] = ReadMaskImage(status_path(i));
    }
    return depth;
  }
  CoarseOptions coarse;
  coarse.method = ParseCoarseMethod(options.coarse);
  coarse.hull.voxel_m = options.hull_voxel_m;
  std::vector<cv::Mat> status;
  const RayCaster caster(
      RingCoarseMesh(capture, coarse, with_status ? &status : nullptr));
  RenderOptions render;
  render.normals = render.ids = false;
  for (int i = 0; i < n; ++i) {
    depth[i] = caster.Render(rig.cameras[i], render).depth_m;
    WriteImageAtomic(dir / (rig.cameras[i].name + ".tiff"), depth[i]);
    if (with_status && !status[i].empty()) {
      WriteImageAtomic(status_path(i), status[i]);
      (*unmatched)[i] = status[i];
    }
  }
  return depth;
}

}  // namespace

int RingThirdView(const Rig& rig, const RingLayout& layout, int m, int n) {
  std::vector<int> ring;
  for (int k = 0; k < static_cast<int>(rig.cameras.size()); ++k)
    if (IsRingCamera(rig.cameras[k])) ring.push_back(k);
  return ThirdView(rig, layout, m, n, ring);
}

namespace {

// Adds RingThirdView with its coarse depth to `pair`; none on a rig without
// one. `change` (optional) alters o's image (augmentation).
void AddRingThirdView(const Capture& capture, const Rig& rig,
                      const RingLayout& layout, int m, int n,
                      const std::vector<cv::Mat>& coarse, PairData* pair,
                      const std::function<cv::Mat(cv::Mat)>& change = {}) {
  const int o = RingThirdView(rig, layout, m, n);
  if (o < 0) return;
  cv::Mat image_o = capture.LoadImage(o);
  if (change) image_o = change(image_o);
  AddThirdView(rig.cameras[o], image_o, coarse[o], pair);
}

// A smooth random offset field (metres) over an image.
cv::Mat SmoothNoise(cv::Size size, double amplitude, Random& rng) {
  cv::Mat small(6, 6, CV_32F);
  for (int y = 0; y < 6; ++y)
    for (int x = 0; x < 6; ++x)
      small.at<float>(y, x) = static_cast<float>(amplitude * rng.Normal());
  cv::Mat field;
  cv::resize(small, field, size, 0, 0, cv::INTER_CUBIC);
  return field;
}

struct PairSource {
  std::vector<fs::path> captures;
  fs::path cache;
  const TrainingOptions* options;

  PairData Make(Random& rng) const {
    for (int attempt = 0; attempt < 20; ++attempt) {
      const fs::path& dir =
          captures[rng.Index(static_cast<int>(captures.size()))];
      const Capture capture = ReadCapture(dir);
      const Rig rig = capture.UndistortedRig();
      const auto layout = ComputeRingLayout(rig);
      // A costnet's pairs start from ring views, whose matching it knows.
      const bool costnet = options->method == "costnet";
      std::vector<std::pair<int, int>> candidates;
      for (size_t a = 0; a < rig.cameras.size(); ++a)
        for (size_t b = 0; b < rig.cameras.size(); ++b) {
          if (a == b || (costnet && !IsRingCamera(rig.cameras[a]))) continue;
          const double angle = AngleBetweenDeg(rig.cameras[a], rig.cameras[b],
                                               layout.subject_center);
          if (angle >= options->min_angle_deg &&
              angle <= options->max_angle_deg)
            candidates.push_back({static_cast<int>(a), static_cast<int>(b)});
        }
      if (candidates.empty()) continue;
      const auto [m, n] =
          candidates[rng.Index(static_cast<int>(candidates.size()))];
      std::vector<cv::Mat> unmatched;
      const std::vector<cv::Mat> coarse =
          CoarseDepths(capture, rig, cache / dir.filename(), *options,
                       costnet ? &unmatched : nullptr);
      cv::Mat perturbed = coarse[m].clone();
      // Half the pairs keep the coarse stage's own errors.
      if (options->coarse_perturbation_m > 0 && rng.Bernoulli(0.5)) {
        const cv::Mat noise =
            SmoothNoise(perturbed.size(), options->coarse_perturbation_m, rng);
        perturbed += noise;
        perturbed.setTo(0, coarse[m] <= 0);
        perturbed = cv::max(perturbed, 0);
      }
      cv::Mat image_m = capture.LoadImage(m), image_n = capture.LoadImage(n);
      if (options->augment) {
        image_m = AugmentImage(image_m, rng.Next());
        image_n = AugmentImage(image_n, rng.Next());
      }
      PairData pair = MakePairData(
          rig.cameras[m], rig.cameras[n], image_m, image_n, capture.LoadMask(m),
          perturbed, capture.LoadGtDepth(m), capture.LoadGtDepth(n));
      if (costnet) {
        pair.unmatched = unmatched[m];
        // The labels of o follow the pair's (perhaps perturbed) coarse depth.
        AddRingThirdView(
            capture, rig, layout, m, n, coarse, &pair, [&](cv::Mat image) {
              return options->augment ? AugmentImage(image, rng.Next()) : image;
            });
      }
      if (cv::countNonZero(pair.gt_weight) > 1000) return pair;
    }
    Fail(
        "train: could not find a usable pair ({}-{} degrees apart with ground "
        "truth)",
        options->min_angle_deg, options->max_angle_deg);
  }
};

// A whole validation pair and its ground-truth flow.
struct ValidationPair {
  std::string name;
  PairData pair;
  cv::Mat gt_flow;
  cv::Mat unmatched;  // CV_8U, may be empty (then not scored apart)
};

// Pair i of the validation captures: cam00 against extra<angle> (20, 30,
// 45 in turn) where the capture has them, else cam00's ring neighbour.
std::vector<ValidationPair> MakeValidationPairs(const TrainingOptions& options,
                                                const fs::path& cache) {
  std::vector<ValidationPair> out;
  if (options.validation.empty() || options.validation_pairs == 0) return out;
  const std::vector<fs::path> captures =
      FindTrainingCaptures(options.validation);
  const char* angles[] = {"extra20", "extra30", "extra45"};
  for (int i = 0; i < options.validation_pairs; ++i) {
    const fs::path& dir = captures[i % captures.size()];
    const Capture capture = ReadCapture(dir);
    const Rig rig = capture.UndistortedRig();
    const int m = rig.Find("cam00") >= 0 ? rig.Find("cam00") : 0;
    int n = rig.Find(angles[i % 3]);
    if (n < 0) n = (m + 1) % static_cast<int>(rig.cameras.size());
    std::vector<cv::Mat> unmatched;
    const std::vector<cv::Mat> coarse =
        CoarseDepths(capture, rig, cache / ("val_" + dir.filename().string()),
                     options, &unmatched);
    ValidationPair v;
    v.name = dir.filename().string() + ":" + rig.cameras[n].name;
    const cv::Mat gt_m = capture.LoadGtDepth(m);
    v.pair = MakePairData(rig.cameras[m], rig.cameras[n], capture.LoadImage(m),
                          capture.LoadImage(n), capture.LoadMask(m), coarse[m],
                          gt_m, capture.LoadGtDepth(n));
    if (options.method == "costnet") {
      v.pair.unmatched = unmatched[m];
      AddRingThirdView(capture, rig, ComputeRingLayout(rig), m, n, coarse,
                       &v.pair);
    }
    v.unmatched = unmatched[m];
    v.gt_flow = ComputePairMaps(rig.cameras[m], rig.cameras[n], gt_m).flow;
    out.push_back(std::move(v));
  }
  return out;
}

struct ValidationScore {
  double avg_err_px = 0, below_1px = 0;
  double unmatched_avg_err_px = 0;  // where the coarse stage did not match
};

// AvgErr and < 1 px share of the flow at 10 steps over all supervised pixels.
// `model` null: the coarse flow itself (the baseline to beat).
ValidationScore ScoreValidation(const StereoModel* model,
                                const std::vector<ValidationPair>& pairs,
                                int num_threads) {
  double sum = 0, below = 0, count = 0, sum_u = 0, count_u = 0;
  for (const ValidationPair& v : pairs) {
    ThrowIfInterrupted();
    PairRefinement r;
    if (model) {
      InferenceOptions inference;
      inference.steps = std::min(10, model->config().T);
      inference.num_threads = num_threads;
      inference.seed = 1;
      r = RefineWithModel(*model, v.pair, inference);
    } else {
      r = FinishRefinement(v.pair, cv::Mat::zeros(v.pair.valid.size(), CV_32F));
    }
    for (int y = 0; y < v.pair.valid.rows; ++y)
      for (int x = 0; x < v.pair.valid.cols; ++x) {
        if (!v.pair.gt_weight.at<uint8_t>(y, x)) continue;
        const cv::Vec2f d =
            r.flow.at<cv::Vec2f>(y, x) - v.gt_flow.at<cv::Vec2f>(y, x);
        const double e = std::hypot(d[0], d[1]);
        sum += e;
        below += e < 1.0;
        ++count;
        if (!v.unmatched.empty() && v.unmatched.at<uint8_t>(y, x)) {
          sum_u += e;
          ++count_u;
        }
      }
  }
  ValidationScore s;
  if (count > 0) {
    s.avg_err_px = sum / count;
    s.below_1px = below / count;
  }
  if (count_u > 0) s.unmatched_avg_err_px = sum_u / count_u;
  return s;
}

// Ranks must start from the same weights (the same --resume checkpoint).
void CheckRanksAgree(DistributedGroup* group, double checksum, int64_t step) {
  std::vector<float> v = {static_cast<float>(checksum),
                          static_cast<float>(step)};
  group->AllReduceSum(&v, step);
  const float n = static_cast<float>(group->world_size());
  if (std::abs(v[0] - n * static_cast<float>(checksum)) >
          1e-4f * std::abs(v[0]) ||
      v[1] != n * static_cast<float>(step))
    Fail(
        "train: rank {} starts at step {} from weights that differ from the "
        "other ranks' (all ranks must see the same --output and --resume)",
        group->rank(), step);
}

fs::path BestModelPath(const fs::path& model_path) {
  return model_path.parent_path() / (model_path.stem().string() + ".best" +
                                     model_path.extension().string());
}

// Losses over the steps since the last progress line.
struct LossWindow {
  double sum = 0, band_sum[kTimeBands] = {};
  int n = 0, band_n[kTimeBands] = {};

  void Add(const TrainStepResult& r) {
    sum += r.loss;
    ++n;
    for (int k = 0; k < kTimeBands; ++k)
      if (r.band_count[k]) {
        band_sum[k] += r.band_loss[k] * r.band_count[k];
        band_n[k] += r.band_count[k];
      }
  }
  double Mean() const { return sum / n; }
  std::vector<double> Bands() const {  // -1 where no patch fell
    std::vector<double> bands;
    for (int k = 0; k < kTimeBands; ++k)
      bands.push_back(band_n[k] ? band_sum[k] / band_n[k] : -1.0);
    return bands;
  }
};

std::vector<std::string> PathStrings(const std::vector<fs::path>& paths) {
  std::vector<std::string> out;
  for (const auto& p : paths) out.push_back(p.string());
  return out;
}

// What a model was trained on, for its header.
nlohmann::json TrainedOn(const TrainingOptions& options, size_t captures) {
  return {
      {"captures", captures},
      {"data", PathStrings(options.data)},
      {"validation", PathStrings(options.validation)},
      {"pair_angles_deg", {options.min_angle_deg, options.max_angle_deg}},
      {"coarse",
       fmt::format("{} on the ring cameras (hull {} m), perturbed on half "
                   "the pairs by {} m",
                   options.coarse == "mvs" ? "coarse stage (hull + matching)"
                                           : "visual hull",
                   options.hull_voxel_m, options.coarse_perturbation_m)},
      {"augment", options.augment},
      {"patch", options.train.patch},
      {"batch", options.train.batch},
      {"learning_rate", options.train.learning_rate},
      {"warmup_steps", options.train.warmup_steps},
      {"final_lr_fraction", options.train.final_lr_fraction},
      {"ema_decay", options.train.ema_decay},
      {"hard_weight", options.train.hard_weight},
      {"hard_threshold_px", options.train.hard_threshold_px},
      {"unmatched_weight", options.train.unmatched_weight},
      {"ranks", options.distributed.world_size},
      {"accumulate", options.train.accumulate}};
}

// One training run (TrainStereoModel), as named steps over its state.
class TrainingRun {
 public:
  explicit TrainingRun(const TrainingOptions& options)
      : options_(options),
        rank_(options.distributed.rank),
        lead_(rank_ == 0),
        state_path_(options.model_path.string() + ".adam"),
        raw_path_(options.model_path.string() + ".raw"),
        log_path_(options.model_path.string() + ".train.json"),
        best_path_(BestModelPath(options.model_path)),
        resuming_(options.resume && fs::exists(options.model_path)) {}

  int64_t Run() {
    JoinRanks();
    source_ = PairSource{FindTrainingCaptures(options_.data),
                         fs::path(options_.model_path.string() + ".cache"),
                         &options_};
    LoadOrCreateModel();
    if (resuming_) Resume();
    if (group_)
      CheckRanksAgree(group_.get(), trainer_->WeightChecksum(), step_);
    model_->mutable_config().trained_on =
        TrainedOn(options_, source_.captures.size());
    Say(fmt::format("{} captures; {} parameters; filling a pool of {} pairs",
                    source_.captures.size(), model_->NumParameters(),
                    options_.pool));
    PrepareValidation();
    if (options_.prepare_only) {
      FillCoarseCaches();
      return step_;
    }
    FillPool();
    TrainSteps();
    Finish();
    return step_;
  }

 private:
  void Say(const std::string& s) const {
    if (options_.progress && lead_) options_.progress(s);
  }

  void JoinRanks() {
    if (!options_.distributed.Enabled()) return;
    if (options_.progress)
      options_.progress(fmt::format("rank {} of {}: joining at {}:{}", rank_,
                                    options_.distributed.world_size,
                                    options_.distributed.master_addr,
                                    options_.distributed.master_port));
    group_ = std::make_unique<DistributedGroup>(options_.distributed);
  }

  // The raw weights continue training; MODEL.dsm holds their average.
  void LoadOrCreateModel() {
    if (resuming_) {
      model_.emplace(StereoModel::Load(
          fs::exists(raw_path_) ? raw_path_ : options_.model_path));
    } else {
      StereoModelConfig config = options_.config;
      config.method = options_.method;
      model_.emplace(StereoModel::Create(config, options_.seed));
    }
    TrainOptions train = options_.train;
    train.total_steps = options_.steps;
    train.group = group_.get();
    trainer_ = std::make_unique<StereoTrainer>(&*model_, train);
  }

  void Resume() {
    step_ = model_->config().train_steps;
    if (fs::exists(raw_path_))
      trainer_->SetEma(StereoModel::Load(options_.model_path));
    if (fs::exists(state_path_)) trainer_->LoadState(state_path_);
    if (fs::exists(log_path_)) ReadLog();
    Say(fmt::format("resuming {} at step {}", options_.model_path.string(),
                    step_));
  }

  void ReadLog() {
    log_ = nlohmann::json::parse(ReadFile(log_path_), nullptr, false);
    if (!log_.is_object())
      Fail(
          "{}: not a training log (broken JSON); move it away to start "
          "a new one",
          log_path_.string());
    if (!log_.contains("losses") || !log_["losses"].is_array())
      log_["losses"] = nlohmann::json::array();
    if (!log_.contains("validation") || !log_["validation"].is_array())
      log_["validation"] = nlohmann::json::array();
    if (log_.contains("best_avg_err_px") && log_["best_avg_err_px"].is_number())
      best_ = log_["best_avg_err_px"].get<double>();
  }

  // Rank 0 scores the validation pairs, first with the coarse flow.
  void PrepareValidation() {
    if (lead_) validation_ = MakeValidationPairs(options_, source_.cache);
    for (const ValidationPair& v : validation_)
      validation_pointers_.push_back(&v.pair);
    if (validation_.empty()) return;
    const ValidationScore coarse =
        ScoreValidation(nullptr, validation_, options_.train.num_threads);
    Say(
        fmt::format("validation: {} pairs; the coarse flow: AvgErr {:.3f} px, "
                    "{:.1f} % < 1 px, unmatched AvgErr {:.3f} px",
                    validation_.size(), coarse.avg_err_px,
                    100 * coarse.below_1px, coarse.unmatched_avg_err_px));
    log_["validation_coarse"] = {
        {"avg_err_px", coarse.avg_err_px},
        {"below_1px", coarse.below_1px},
        {"unmatched_avg_err_px", coarse.unmatched_avg_err_px}};
  }

  void FillCoarseCaches() {
    for (size_t i = 0; i < source_.captures.size(); ++i) {
      ThrowIfInterrupted();
      const Capture capture = ReadCapture(source_.captures[i]);
      // A costnet's cache holds where the coarse stage matched, too.
      std::vector<cv::Mat> unmatched;
      CoarseDepths(capture, capture.UndistortedRig(),
                   source_.cache / source_.captures[i].filename(), options_,
                   options_.method == "costnet" ? &unmatched : nullptr);
      Say(fmt::format("coarse cache {}/{}", i + 1, source_.captures.size()));
    }
  }

  // Every rank draws its own pairs.
  void FillPool() {
    rng_ = Random(options_.seed * 7777 + step_ + 104729 * rank_);
    for (int i = 0; i < options_.pool; ++i) {
      ThrowIfInterrupted();
      pool_.push_back(source_.Make(rng_));
      Say(fmt::format("pool {}/{}", i + 1, options_.pool));
    }
  }

  void SaveEma(const fs::path& path) {
    CopyWeights(trainer_->ema(), &*ema_out_);
    ema_out_->mutable_config() = model_->config();
    ema_out_->Save(path);
  }

  void Checkpoint() {
    if (!lead_) return;
    model_->mutable_config().train_steps = step_;
    model_->Save(raw_path_);
    SaveEma(options_.model_path);
    trainer_->SaveState(state_path_);
    log_["steps"] = step_;
    if (std::isfinite(best_)) log_["best_avg_err_px"] = best_;
    WriteFileAtomic(log_path_, log_.dump() + "\n");
  }

  void Validate() {
    if (validation_.empty()) return;
    const std::vector<double> bands = trainer_->ValidationLoss(
        validation_pointers_, 424242, options_.validation_patches);
    const ValidationScore score = ScoreValidation(&trainer_->ema(), validation_,
                                                  options_.train.num_threads);
    const bool improved = score.avg_err_px < best_;
    Say(fmt::format(
        "validation at step {}: loss per t band {:.4f} {:.4f} {:.4f}, "
        "AvgErr {:.3f} px, {:.1f} % < 1 px, unmatched {:.3f} px{}",
        step_, bands[0], bands[1], bands[2], score.avg_err_px,
        100 * score.below_1px, score.unmatched_avg_err_px,
        improved ? " (best)" : ""));
    log_["validation"].push_back(
        {{"step", step_},
         {"loss_bands", bands},
         {"avg_err_px", score.avg_err_px},
         {"below_1px", score.below_1px},
         {"unmatched_avg_err_px", score.unmatched_avg_err_px}});
    if (improved) {
      best_ = score.avg_err_px;
      model_->mutable_config().train_steps = step_;
      SaveEma(best_path_);
      log_["best_step"] = step_;
    }
  }

  void ReportProgress(const LossWindow& window, double steps_per_s) {
    const std::vector<double> bands = window.Bands();
    Say(fmt::format(
        "step {}/{}  loss {:.4f}  t bands {:.3f} {:.3f} {:.3f}  lr {:.2e}  "
        "{:.2f} steps/s  ETA {:.0f} min",
        step_, options_.steps, window.Mean(), bands[0], bands[1], bands[2],
        trainer_->LearningRate(step_), steps_per_s,
        (options_.steps - step_) / steps_per_s / 60));
    log_["losses"].push_back({step_, window.Mean(), bands});
  }

  void TrainSteps() {
    ema_out_.emplace(StereoModel::Create(model_->config(), 0));
    const auto start = std::chrono::steady_clock::now();
    const int64_t first = step_;
    LossWindow window;
    while (step_ < options_.steps && !stopped_) {
      // Alone: stop at once. With ranks: all stop after the same step.
      if (!group_ && InterruptRequested()) break;
      std::vector<const PairData*> pointers;
      for (const PairData& p : pool_) pointers.push_back(&p);
      const TrainStepResult r =
          trainer_->Step(pointers, options_.seed * 1000003 + step_, step_);
      ++step_;
      stopped_ = group_ && r.stop_requested;
      window.Add(r);
      if (step_ % options_.refresh_every == 0)
        pool_[rng_.Index(static_cast<int>(pool_.size()))] = source_.Make(rng_);
      if (step_ % 20 == 0) {
        const double elapsed = std::chrono::duration<double>(
                                   std::chrono::steady_clock::now() - start)
                                   .count();
        ReportProgress(window, (step_ - first) / elapsed);
        window = LossWindow();
      }
      if (step_ % options_.validate_every == 0 && !stopped_) {
        // A stop during the validation still saves the checkpoint below.
        try {
          Validate();
        } catch (const Interrupted&) {
          break;
        }
        if (group_) group_->Barrier(step_);  // the others wait for rank 0
      }
      if (step_ % options_.checkpoint_every == 0) Checkpoint();
    }
  }

  void Finish() {
    Checkpoint();
    if (group_) group_->Barrier(step_);  // rank 0's files are complete
    if (stopped_ && !InterruptRequested())
      Say(fmt::format("stopped at step {}: another rank was interrupted",
                      step_));
    if (InterruptRequested()) {
      Say(fmt::format("checkpoint saved at step {}; --resume continues",
                      step_));
      ThrowIfInterrupted();
    }
  }

  const TrainingOptions& options_;
  const int rank_;
  const bool lead_;  // writes checkpoints, validates, reports
  const fs::path state_path_, raw_path_, log_path_, best_path_;
  const bool resuming_;
  std::unique_ptr<DistributedGroup> group_;
  PairSource source_;
  std::optional<StereoModel> model_;
  std::optional<StereoModel> ema_out_;  // the EMA weights, as saved
  std::unique_ptr<StereoTrainer> trainer_;
  int64_t step_ = 0;
  nlohmann::json log_ = {{"losses", nlohmann::json::array()},
                         {"validation", nlohmann::json::array()}};
  double best_ = std::numeric_limits<double>::infinity();
  std::vector<ValidationPair> validation_;
  std::vector<const PairData*> validation_pointers_;
  Random rng_{0};
  std::vector<PairData> pool_;
  bool stopped_ = false;  // some rank was asked to stop
};

}  // namespace

int64_t TrainStereoModel(const TrainingOptions& options) {
  options.Check();
  return TrainingRun(options).Run();
}

}  // namespace diffustereo
