#include "diffustereo/stereo/training.h"

#include <chrono>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include "diffustereo/coarse/visual_hull.h"
#include "diffustereo/io/capture.h"
#include "diffustereo/io/image.h"
#include "diffustereo/render/ray_caster.h"
#include "diffustereo/synth/random.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/interrupt.h"

namespace diffustereo {

namespace fs = std::filesystem;

void TrainingOptions::Check() const {
  if (data.empty()) Fail("train: no --data directory");
  if (model_path.empty()) Fail("train: no output model (-o)");
  if (method != "diffusion" && method != "nodiff")
    Fail("train: --method must be diffusion or nodiff, got '{}'", method);
  if (steps < 1) Fail("train: --steps must be positive");
  if (pool < 1 || refresh_every < 1 || checkpoint_every < 1)
    Fail("train: pool, refresh and checkpoint intervals must be positive");
  if (!(min_angle_deg > 0 && max_angle_deg >= min_angle_deg))
    Fail("train: bad pair angle range");
  config.Check();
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

// Coarse depth of every view from the visual hull, cached per capture.
std::vector<cv::Mat> CoarseDepths(const Capture& capture, const Rig& rig,
                                  const fs::path& cache, double voxel) {
  const int n = static_cast<int>(rig.cameras.size());
  std::vector<cv::Mat> depth(n);
  bool cached = true;
  for (int i = 0; i < n && cached; ++i)
    cached = fs::exists(cache / (rig.cameras[i].name + ".tiff"));
  if (cached) {
    for (int i = 0; i < n; ++i)
      depth[i] = ReadFloatMap(cache / (rig.cameras[i].name + ".tiff"));
    return depth;
  }
  std::vector<cv::Mat> masks;
  for (int i = 0; i < n; ++i) masks.push_back(capture.LoadMask(i));
  VisualHullOptions hull;
  hull.voxel_m = voxel;
  const RayCaster caster(VisualHull(rig, masks, hull));
  RenderOptions render;
  render.normals = render.ids = false;
  for (int i = 0; i < n; ++i) {
    depth[i] = caster.Render(rig.cameras[i], render).depth_m;
    WriteImageAtomic(cache / (rig.cameras[i].name + ".tiff"), depth[i]);
  }
  return depth;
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
      std::vector<std::pair<int, int>> candidates;
      for (size_t a = 0; a < rig.cameras.size(); ++a)
        for (size_t b = 0; b < rig.cameras.size(); ++b) {
          if (a == b) continue;
          const double angle = AngleBetweenDeg(rig.cameras[a], rig.cameras[b],
                                               layout.subject_center);
          if (angle >= options->min_angle_deg &&
              angle <= options->max_angle_deg)
            candidates.push_back({static_cast<int>(a), static_cast<int>(b)});
        }
      if (candidates.empty()) continue;
      const auto [m, n] =
          candidates[rng.Index(static_cast<int>(candidates.size()))];
      const std::vector<cv::Mat> coarse = CoarseDepths(
          capture, rig, cache / dir.filename(), options->hull_voxel_m);
      cv::Mat perturbed = coarse[m].clone();
      if (options->coarse_perturbation_m > 0) {
        const cv::Mat noise =
            SmoothNoise(perturbed.size(), options->coarse_perturbation_m, rng);
        perturbed += noise;
        perturbed.setTo(0, coarse[m] <= 0);
        perturbed = cv::max(perturbed, 0);
      }
      PairData pair =
          MakePairData(rig.cameras[m], rig.cameras[n], capture.LoadImage(m),
                       capture.LoadImage(n), capture.LoadMask(m), perturbed,
                       capture.LoadGtDepth(m), capture.LoadGtDepth(n));
      if (cv::countNonZero(pair.gt_weight) > 1000) return pair;
    }
    Fail(
        "train: could not find a usable pair ({}-{} degrees apart with ground "
        "truth)",
        options->min_angle_deg, options->max_angle_deg);
  }
};

}  // namespace

int64_t TrainStereoModel(const TrainingOptions& options) {
  options.Check();
  const auto say = [&](const std::string& s) {
    if (options.progress) options.progress(s);
  };
  PairSource source{FindTrainingCaptures(options.data),
                    fs::path(options.model_path.string() + ".cache"), &options};
  const fs::path state_path = options.model_path.string() + ".adam";
  const fs::path log_path = options.model_path.string() + ".train.json";
  StereoModel model = [&] {
    if (options.resume && fs::exists(options.model_path))
      return StereoModel::Load(options.model_path);
    StereoModelConfig config = options.config;
    config.method = options.method;
    return StereoModel::Create(config, options.seed);
  }();
  StereoTrainer trainer(&model, options.train);
  int64_t step = 0;
  nlohmann::json log = {{"losses", nlohmann::json::array()}};
  if (options.resume && fs::exists(options.model_path)) {
    step = model.config().train_steps;
    if (fs::exists(state_path)) trainer.LoadState(state_path);
    if (fs::exists(log_path)) {
      log = nlohmann::json::parse(ReadFile(log_path), nullptr, false);
      if (!log.is_object())
        Fail(
            "{}: not a training log (broken JSON); move it away to start "
            "a new one",
            log_path.string());
      if (!log.contains("losses") || !log["losses"].is_array())
        log["losses"] = nlohmann::json::array();
    }
    say(fmt::format("resuming {} at step {}", options.model_path.string(),
                    step));
  }
  model.mutable_config().trained_on = {
      {"captures", source.captures.size()},
      {"data",
       [&] {
         std::vector<std::string> d;
         for (const auto& p : options.data) d.push_back(p.string());
         return d;
       }()},
      {"pair_angles_deg", {options.min_angle_deg, options.max_angle_deg}},
      {"coarse",
       fmt::format("visual hull at {} m, perturbed by {} m",
                   options.hull_voxel_m, options.coarse_perturbation_m)},
      {"patch", options.train.patch},
      {"batch", options.train.batch},
      {"learning_rate", options.train.learning_rate}};
  say(fmt::format("{} captures; {} parameters; filling a pool of {} pairs",
                  source.captures.size(), model.NumParameters(), options.pool));
  Random rng(options.seed * 7777 + step);
  std::vector<PairData> pool;
  for (int i = 0; i < options.pool; ++i) {
    ThrowIfInterrupted();
    pool.push_back(source.Make(rng));
  }
  auto checkpoint = [&] {
    model.mutable_config().train_steps = step;
    model.Save(options.model_path);
    trainer.SaveState(state_path);
    log["steps"] = step;
    WriteFileAtomic(log_path, log.dump() + "\n");
  };
  const auto start = std::chrono::steady_clock::now();
  const int64_t first = step;
  double ema = -1, window = 0;
  int window_n = 0;
  while (step < options.steps) {
    if (InterruptRequested()) break;
    std::vector<const PairData*> pointers;
    for (const PairData& p : pool) pointers.push_back(&p);
    const double loss = trainer.Step(pointers, options.seed * 1000003 + step);
    ++step;
    ema = ema < 0 ? loss : 0.98 * ema + 0.02 * loss;
    window += loss;
    ++window_n;
    if (step % options.refresh_every == 0)
      pool[rng.Index(static_cast<int>(pool.size()))] = source.Make(rng);
    if (step % 20 == 0) {
      const double elapsed = std::chrono::duration<double>(
                                 std::chrono::steady_clock::now() - start)
                                 .count();
      const double rate = (step - first) / elapsed;
      say(
          fmt::format("step {}/{}  loss {:.4f} (ema {:.4f})  {:.2f} steps/s  "
                      "ETA {:.0f} min",
                      step, options.steps, window / window_n, ema, rate,
                      (options.steps - step) / rate / 60));
      log["losses"].push_back({step, window / window_n});
      window = 0;
      window_n = 0;
    }
    if (step % options.checkpoint_every == 0) checkpoint();
  }
  checkpoint();
  if (InterruptRequested()) {
    say(fmt::format("checkpoint saved at step {}; --resume continues", step));
    ThrowIfInterrupted();
  }
  return step;
}

}  // namespace diffustereo
