// Visual hull at 4 mm, the maps of 16 neighbour pairs and the whole coarse
// stage (hull or matching in the hull) at 8 x 1024^2.
#include <benchmark/benchmark.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>
#include <random>

#include "bench_capture.h"
#include "diffustereo/coarse/body_prior.h"
#include "diffustereo/coarse/coarse_stage.h"
#include "diffustereo/coarse/patch_alignment.h"
#include "diffustereo/coarse/visual_hull.h"
#include "diffustereo/geometry/pair_geometry.h"
#include "diffustereo/io/mesh_io.h"
#include "diffustereo/render/ray_caster.h"
#include "diffustereo/synth/synth_capture.h"
#include "diffustereo/util/data_dir.h"

namespace diffustereo {
namespace {

void BM_VisualHull4mm(benchmark::State& state) {
  const Capture& capture = BenchCapture();
  std::vector<cv::Mat> masks;
  for (size_t i = 0; i < capture.rig.cameras.size(); ++i)
    masks.push_back(capture.LoadMask(static_cast<int>(i)));
  for (auto _ : state) {
    TriangleMesh hull = VisualHull(capture.rig, masks);
    state.counters["faces"] = hull.NumFaces();
  }
}
BENCHMARK(BM_VisualHull4mm)
    ->Unit(benchmark::kSecond)
    ->UseRealTime()
    ->Iterations(3);

void BM_DepthAndMaps16Pairs(benchmark::State& state) {
  const Capture& capture = BenchCapture();
  std::vector<cv::Mat> masks;
  for (size_t i = 0; i < capture.rig.cameras.size(); ++i)
    masks.push_back(capture.LoadMask(static_cast<int>(i)));
  const TriangleMesh hull = VisualHull(capture.rig, masks);
  const Rig& rig = capture.rig;
  const auto pairs = NeighbourPairs(rig, ComputeRingLayout(rig));
  RenderOptions render;
  render.normals = render.ids = false;
  for (auto _ : state) {
    const RayCaster caster(hull);
    std::vector<cv::Mat> depth;
    for (const Camera& c : rig.cameras)
      depth.push_back(caster.Render(c, render).depth_m);
    for (const CameraPair& p : pairs) {
      PairMaps maps =
          ComputePairMaps(rig.cameras[p.m], rig.cameras[p.n], depth[p.m]);
      cv::Mat visible = VisibilityMask(rig.cameras[p.m], depth[p.m],
                                       rig.cameras[p.n], depth[p.n]);
      benchmark::DoNotOptimize(visible.data);
    }
  }
}
BENCHMARK(BM_DepthAndMaps16Pairs)
    ->Unit(benchmark::kSecond)
    ->UseRealTime()
    ->Iterations(3);

// The whole coarse stage with its files: arg 0 = visual hull only, 1 = the
// default (matching inside the hull, meshing). Median of 3 runs.
void BM_CoarseStageWithFiles(benchmark::State& state) {
  const Capture& capture = BenchCapture();
  const auto work =
      std::filesystem::temp_directory_path() / "ds_bench_coarse_work";
  CoarseResult r;
  for (auto _ : state) {
    CoarseOptions options;
    options.method = state.range(0) ? CoarseMethod::kMvs : CoarseMethod::kHull;
    r = RunCoarse(capture, work, options);
  }
  state.counters["hull_s"] = r.hull_seconds;
  state.counters["match_s"] = r.match_seconds;
  state.counters["mesh_s"] = r.mesh_seconds;
  state.counters["maps_s"] = r.maps_seconds;
  state.counters["body_s"] = r.body_seconds;
}
BENCHMARK(BM_CoarseStageWithFiles)
    ->Arg(0)
    ->Arg(1)
    ->Unit(benchmark::kSecond)
    ->UseRealTime()
    ->Iterations(1)
    ->Repetitions(3)
    ->ReportAggregatesOnly(true);

// One 15 x 15 patch aligned in another image under a known affine warp,
// from a start 1 px off: arg 0 = AlignPatch, 1 = cv::findTransformECC
// (affine, 30 iterations, as the rig refinement used it). us = time per
// alignment, err_px = mean distance of the found centre to the truth.
void BM_PatchAlignment(benchmark::State& state) {
  const int size = 512;
  cv::Mat from(size, size, CV_8UC1), to(size, size, CV_8UC1);
  std::mt19937 rng(1);
  cv::Mat noise(size, size, CV_32F);
  cv::randu(noise, 0, 255);
  cv::GaussianBlur(noise, noise, cv::Size(0, 0), 1.5);
  noise.convertTo(from, CV_8U, 3, -3 * 127.0 + 127);
  const cv::Mat M =
      (cv::Mat_<double>(2, 3) << 1.03, 0.02, 3.3, -0.015, 0.97, -2.7);
  cv::warpAffine(from, to, M, from.size(), cv::INTER_CUBIC);
  std::uniform_int_distribution<int> pick(64, size - 64);
  std::uniform_real_distribution<double> off(-1, 1);
  const int n = 1000;
  double err = 0, seconds = 0;
  int found = 0;
  for (auto _ : state) {
    const auto start = std::chrono::steady_clock::now();
    err = 0;
    found = 0;
    for (int i = 0; i < n; ++i) {
      const int x = pick(rng), y = pick(rng);
      const Eigen::Vector2d truth(
          M.at<double>(0, 0) * x + M.at<double>(0, 1) * y + M.at<double>(0, 2),
          M.at<double>(1, 0) * x + M.at<double>(1, 1) * y + M.at<double>(1, 2));
      const Eigen::Vector2d start = truth + Eigen::Vector2d(off(rng), off(rng));
      Eigen::Vector2d pixel;
      if (state.range(0) == 0) {
        const PatchAlignment r =
            AlignPatch(from, {x, y}, to, start, Eigen::Matrix2d::Identity());
        if (!r.ok || r.correlation < 0.9) continue;
        pixel = r.pixel;
      } else {
        const int h = 7, margin = 15;
        cv::Mat patch, region;
        from(cv::Rect(x - h, y - h, 2 * h + 1, 2 * h + 1))
            .convertTo(patch, CV_32F);
        const int bx = static_cast<int>(std::lround(start.x())) - margin,
                  by = static_cast<int>(std::lround(start.y())) - margin;
        to(cv::Rect(bx, by, 2 * margin + 1, 2 * margin + 1))
            .convertTo(region, CV_32F);
        cv::Mat warp = (cv::Mat_<float>(2, 3) << 1, 0, start.x() - bx - h, 0, 1,
                        start.y() - by - h);
        double rho = 0;
        try {
          rho = cv::findTransformECC(
              patch, region, warp, cv::MOTION_AFFINE,
              cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS,
                               30, 1e-4),
              cv::noArray(), 1);
        } catch (const cv::Exception&) {
          continue;
        }
        if (rho < 0.9) continue;
        pixel = Eigen::Vector2d(
            warp.at<float>(0, 0) * h + warp.at<float>(0, 1) * h +
                warp.at<float>(0, 2) + bx,
            warp.at<float>(1, 0) * h + warp.at<float>(1, 1) * h +
                warp.at<float>(1, 2) + by);
      }
      err += (pixel - truth).norm();
      ++found;
    }
    seconds +=
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
            .count();
  }
  state.counters["us"] = 1e6 * seconds / (n * state.iterations());
  state.counters["found"] = found;
  state.counters["err_px"] = found ? err / found : 0;
}
BENCHMARK(BM_PatchAlignment)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

// What testing and refining the rig adds to the coarse stage (no body
// prior, no pair maps): arg 0 = exact cameras, 1 = cameras.json off by
// 2 mm / 0.1 deg; arg 1 = refinement off / on. rig_s is the part the
// refinement adds (CoarseResult::rig_seconds). Median of 3 runs.
void BM_CoarseRigRefinement(benchmark::State& state) {
  const Capture& capture =
      state.range(0) ? NoisyBenchCapture() : BenchCapture();
  const auto work =
      std::filesystem::temp_directory_path() / "ds_bench_rig_work";
  CoarseResult r;
  for (auto _ : state) {
    CoarseOptions options;
    options.body.enabled = false;
    options.write_pair_maps = false;
    options.refine_rig = state.range(1) != 0;
    r = RunCoarse(capture, work, options);
  }
  state.counters["rig_s"] = r.rig_seconds;
  state.counters["hull_s"] = r.hull_seconds;
  state.counters["match_s"] = r.match_seconds;
  state.counters["refined"] = r.rig_refinement.refined;
  state.counters["tracks_s"] = r.rig_refinement.tracks_s;
  state.counters["adjust_s"] = r.rig_refinement.adjust_s;
}
BENCHMARK(BM_CoarseRigRefinement)
    ->Args({0, 0})
    ->Args({0, 1})
    ->Args({1, 0})
    ->Args({1, 1})
    ->Unit(benchmark::kSecond)
    ->UseRealTime()
    ->Iterations(1)
    ->Repetitions(3)
    ->ReportAggregatesOnly(true);

// The body fit alone (coarse matches of the bench capture, masks, hull),
// as the coarse stage runs it. Median of 3 runs.
void BM_BodyFit(benchmark::State& state) {
  const Capture& capture = BenchCapture();
  const auto work =
      std::filesystem::temp_directory_path() / "ds_bench_body_work";
  const Rig rig = capture.UndistortedRig();
  if (!std::filesystem::exists(work / "coarse.json")) {
    CoarseOptions options;
    options.body.enabled = false;
    options.write_pair_maps = false;
    RunCoarse(capture, work, options);
  }
  const MvsResult match = ReadCoarseMatches(rig, work);
  const TriangleMesh hull = ReadMesh(work / "hull.ply");
  std::vector<cv::Mat> masks;
  for (size_t i = 0; i < rig.cameras.size(); ++i)
    masks.push_back(capture.LoadMask(static_cast<int>(i)));
  BodyPrior prior;
  BodyPriorOptions options;
  prior = FitBodyPrior(rig, masks, match, hull, options, {});  // loads model
  for (auto _ : state)
    prior = FitBodyPrior(rig, masks, match, hull, options, {});
  state.counters["used"] = prior.fit.used;
  state.counters["fit_s"] = prior.fit.seconds;
}
BENCHMARK(BM_BodyFit)
    ->Unit(benchmark::kSecond)
    ->UseRealTime()
    ->Iterations(1)
    ->Repetitions(3)
    ->ReportAggregatesOnly(true);

}  // namespace
}  // namespace diffustereo

BENCHMARK_MAIN();
