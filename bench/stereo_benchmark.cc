// Stereo speed and memory with an untrained model of the default size.
//   bench_stereo                     Google Benchmark timings
//   bench_stereo --memory SCALE      peak RSS refining one 1024^2 view pair
//                                    upscaled SCALE times (1, 2, 4)
#include <benchmark/benchmark.h>
#include <fmt/format.h>
#include <sys/resource.h>

#include <cstring>
#include <filesystem>
#include <iostream>
#include <opencv2/imgproc.hpp>

#include "bench_capture.h"
#include "diffustereo/coarse/coarse_stage.h"
#include "diffustereo/io/image.h"
#include "diffustereo/stereo/classical.h"
#include "diffustereo/stereo/inference.h"
#include "diffustereo/stereo/inference_testing.h"
#include "diffustereo/stereo/model.h"
#include "diffustereo/stereo/trainer.h"
#include "diffustereo/synth/synth_capture.h"
#include "diffustereo/util/data_dir.h"

namespace diffustereo {
namespace {

// The pairs of view 0 with both ring neighbours, coarse depth from the hull,
// everything upscaled `scale` times.
std::vector<PairData> ViewPairs(int scale) {
  const Capture& capture = BenchCapture();
  const auto work =
      std::filesystem::temp_directory_path() / "ds_bench_stereo_work";
  if (!std::filesystem::exists(work / "coarse.json")) {
    CoarseOptions options;
    options.write_pair_maps = false;
    RunCoarse(capture, work, options);
  }
  Rig rig = capture.rig;
  std::vector<cv::Mat> images, depth;
  for (size_t i = 0; i < rig.cameras.size(); ++i) {
    cv::Mat image = capture.LoadImage(static_cast<int>(i));
    cv::Mat d = ReadFloatMap(CoarseDepthPath(work, rig.cameras[i].name));
    cv::Mat mask = capture.LoadMask(static_cast<int>(i));
    if (scale > 1) {
      cv::resize(image, image, cv::Size(), scale, scale, cv::INTER_LINEAR);
      cv::resize(d, d, cv::Size(), scale, scale, cv::INTER_NEAREST);
      Camera& c = rig.cameras[i];
      c.width *= scale;
      c.height *= scale;
      c.K(0, 0) *= scale;
      c.K(1, 1) *= scale;
      c.K(0, 2) = (c.K(0, 2) + 0.5) * scale - 0.5;
      c.K(1, 2) = (c.K(1, 2) + 0.5) * scale - 0.5;
    }
    images.push_back(image);
    depth.push_back(d);
  }
  const auto pairs = NeighbourPairs(rig, ComputeRingLayout(rig));
  std::vector<PairData> out;
  for (const CameraPair& p : pairs)
    if (p.m == 0)
      out.push_back(MakePairData(rig.cameras[p.m], rig.cameras[p.n],
                                 images[p.m], images[p.n], cv::Mat(),
                                 depth[p.m], cv::Mat(), cv::Mat()));
  return out;
}

void BM_DiffusionStep128(benchmark::State& state) {
  const StereoModel model = StereoModel::Create(StereoModelConfig{}, 1);
  // A 128^2 crop of a real pair.
  std::vector<PairData> pairs = ViewPairs(1);
  PairData& p = pairs[0];
  const cv::Rect box = cv::boundingRect(p.valid);
  const cv::Point c(box.x + box.width / 2, box.y + box.height / 3);
  cv::Mat keep = cv::Mat::zeros(p.valid.size(), CV_8U);
  keep(cv::Rect(c.x - 64, c.y - 64, 128, 128)).setTo(255);
  p.valid &= keep;
  const cv::Mat y = cv::Mat::zeros(p.valid.size(), CV_32F);
  for (auto _ : state) {
    cv::Mat out = PredictY0(model, p, y, 15, 0);
    benchmark::DoNotOptimize(out.data);
  }
  state.counters["params"] = model.NumParameters();
}
BENCHMARK(BM_DiffusionStep128)->Unit(benchmark::kMillisecond)->UseRealTime();

// One optimiser step (batch 8 x 96^2, one thread) on view 0's pairs with
// ground truth; Arg = feature channels (0: no matching evidence).
void BM_TrainStep(benchmark::State& state) {
  StereoModelConfig config;
  config.feature_channels = static_cast<int>(state.range(0));
  StereoModel model = StereoModel::Create(config, 1);
  const Capture& capture = BenchCapture();
  const Rig rig = capture.rig;
  const auto pairs = NeighbourPairs(rig, ComputeRingLayout(rig));
  std::vector<PairData> data;
  for (const CameraPair& p : pairs)
    if (p.m == 0) {
      const cv::Mat gt_m = capture.LoadGtDepth(p.m);
      cv::Mat coarse = gt_m + 0.003f;
      coarse.setTo(0, gt_m <= 0);
      data.push_back(MakePairData(rig.cameras[p.m], rig.cameras[p.n],
                                  capture.LoadImage(p.m),
                                  capture.LoadImage(p.n), capture.LoadMask(p.m),
                                  coarse, gt_m, capture.LoadGtDepth(p.n)));
    }
  TrainOptions options;
  options.num_threads = 1;
  StereoTrainer trainer(&model, options);
  std::vector<const PairData*> pointers;
  for (const PairData& p : data) pointers.push_back(&p);
  int64_t step = 0;
  for (auto _ : state) {
    const TrainStepResult r = trainer.Step(pointers, step, step);
    benchmark::DoNotOptimize(r.loss);
    ++step;
  }
  state.counters["params"] = model.NumParameters();
}
BENCHMARK(BM_TrainStep)
    ->Arg(0)
    ->Arg(8)
    ->Arg(16)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

void BM_View1024(benchmark::State& state) {
  const StereoModel model = StereoModel::Create(StereoModelConfig{}, 1);
  const std::vector<PairData> pairs = ViewPairs(1);
  InferenceOptions options;
  options.steps = static_cast<int>(state.range(0));
  for (auto _ : state)
    for (const PairData& p : pairs) {
      PairRefinement r = RefineWithModel(model, p, options);
      benchmark::DoNotOptimize(r.depth.data);
    }
  state.counters["valid_px"] = cv::countNonZero(pairs[0].valid);
}
BENCHMARK(BM_View1024)
    ->Arg(10)
    ->Arg(30)
    ->Unit(benchmark::kSecond)
    ->UseRealTime()
    ->Iterations(1);

void BM_ClassicalView1024(benchmark::State& state) {
  const std::vector<PairData> pairs = ViewPairs(1);
  for (auto _ : state)
    for (const PairData& p : pairs) {
      PairRefinement r = RefineClassical(p, ClassicalOptions{});
      benchmark::DoNotOptimize(r.depth.data);
    }
}
BENCHMARK(BM_ClassicalView1024)
    ->Unit(benchmark::kSecond)
    ->UseRealTime()
    ->Iterations(1);

}  // namespace
}  // namespace diffustereo

int main(int argc, char** argv) {
  if (argc == 3 && std::strcmp(argv[1], "--memory") == 0) {
    using namespace diffustereo;
    const int scale = std::atoi(argv[2]);
    const std::vector<PairData> pairs = ViewPairs(scale);
    rusage before;
    getrusage(RUSAGE_SELF, &before);
    const StereoModel model = StereoModel::Create(StereoModelConfig{}, 1);
    InferenceOptions options;
    options.steps = 2;
    RefineWithModel(model, pairs[0], options);
    rusage after;
    getrusage(RUSAGE_SELF, &after);
    std::cout << fmt::format(
        "{}x{}: valid {} px, peak RSS {:.0f} MiB (inputs loaded: {:.0f} MiB)\n",
        pairs[0].m.width, pairs[0].m.height, cv::countNonZero(pairs[0].valid),
        after.ru_maxrss / 1024.0, before.ru_maxrss / 1024.0);
    return 0;
  }
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  return 0;
}
