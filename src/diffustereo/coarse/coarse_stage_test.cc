#include "diffustereo/coarse/coarse_stage.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "diffustereo/body/test_body.h"
#include "diffustereo/eval/rig_metrics.h"
#include "diffustereo/geometry/primitives.h"
#include "diffustereo/io/capture.h"
#include "diffustereo/io/image.h"
#include "diffustereo/io/mesh_io.h"
#include "diffustereo/render/ray_caster.h"
#include "diffustereo/synth/synth_capture.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"

namespace diffustereo {
namespace {

const std::filesystem::path& SmallCapture() {
  static const std::filesystem::path dir = [] {
    const auto d = std::filesystem::temp_directory_path() /
                   ("ds_coarse_cap_" + std::to_string(::getpid()));
    std::filesystem::remove_all(d);
    const BodyModel& body = BundledBody();
    SynthOptions options;
    options.seed = 1002;
    options.views = 6;
    options.resolution = 256;
    options.supersample = 1;
    options.person.subdivisions = 1;
    SynthesizeCapture(&body, options, d);
    return d;
  }();
  return dir;
}

TEST(CoarseStage, WritesMeshDepthAndPairMaps) {
  const Capture capture = ReadCapture(SmallCapture());
  const auto work = SmallCapture().parent_path() /
                    ("ds_coarse_work_" + std::to_string(::getpid()));
  CoarseOptions options;
  options.method = CoarseMethod::kHull;
  options.hull.voxel_m = 0.008;
  const CoarseResult result = RunCoarse(capture, work, options);
  EXPECT_EQ(result.pairs.size(), 12u);
  EXPECT_TRUE(std::filesystem::exists(work / "coarse.ply"));
  EXPECT_TRUE(std::filesystem::exists(work / "coarse.json"));
  const CameraPair& pair = result.pairs[0];
  const std::string m = capture.rig.cameras[pair.m].name;
  const std::string n = capture.rig.cameras[pair.n].name;
  const auto dir = PairDir(work, m, n);
  for (const char* f :
       {"flow_x.tiff", "flow_y.tiff", "epipolar_x.tiff", "epipolar_y.tiff",
        "visible.png", "gt_flow_x.tiff", "gt_flow_y.tiff", "gt_visible.png"})
    EXPECT_TRUE(std::filesystem::exists(dir / f)) << f;

  // The hull contains the person: its depth is in front of the GT depth.
  const cv::Mat coarse = ReadFloatMap(CoarseDepthPath(work, m));
  const cv::Mat gt = capture.LoadGtDepth(pair.m);
  int both = 0, in_front = 0;
  for (int y = 0; y < gt.rows; ++y)
    for (int x = 0; x < gt.cols; ++x) {
      const float c = coarse.at<float>(y, x), g = gt.at<float>(y, x);
      if (c <= 0 || g <= 0) continue;
      ++both;
      in_front += c <= g + 0.003;
    }
  EXPECT_GT(both, 3000);
  EXPECT_GT(static_cast<double>(in_front) / both, 0.99);
  // Every person pixel has coarse depth (the hull covers the silhouette).
  const cv::Mat mask = capture.LoadMask(pair.m);
  EXPECT_LT(cv::countNonZero(mask & (coarse <= 0)),
            0.01 * cv::countNonZero(mask));
  // GT flow and coarse flow agree to a few pixels where both exist.
  const cv::Mat fx = ReadFloatMap(dir / "flow_x.tiff");
  const cv::Mat gx = ReadFloatMap(dir / "gt_flow_x.tiff");
  cv::Mat valid = (coarse > 0) & (gt > 0);
  cv::Mat diff = cv::abs(fx - gx);
  EXPECT_LT(cv::mean(diff, valid)[0], 6.0);
}

TEST(CoarseStage, MeshThatNoCameraSeesIsRefused) {
  const Capture capture = ReadCapture(SmallCapture());
  const auto file = SmallCapture().parent_path() /
                    ("ds_far_mesh_" + std::to_string(::getpid()) + ".ply");
  WriteMesh(file, MakeIcosphere(2, 0.5, {0, -100, 0}));
  CoarseOptions options;
  options.coarse_mesh = file.string();
  try {
    RunCoarse(capture, file.parent_path() / "ds_far_work", options);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("no camera sees"), std::string::npos);
  }
}

// The coarse depth of view `i` rendered from `mesh` with `camera`, against
// the one the stage wrote: the largest difference (m).
double DepthDifference(const std::filesystem::path& work, const Camera& camera,
                       const TriangleMesh& mesh) {
  RenderOptions render;
  render.normals = false;
  render.ids = false;
  const cv::Mat expected = RayCaster(mesh).Render(camera, render).depth_m;
  const cv::Mat written = ReadFloatMap(CoarseDepthPath(work, camera.name));
  return cv::norm(expected, written, cv::NORM_INF);
}

// The share of the searched pixels that matched consistently, from
// coarse.json.
double ConsistentShareOf(const nlohmann::json& info) {
  return info["mvs"]["consistent"].get<double>() /
         info["mvs"]["pixels"].get<double>();
}

// A small, plainly rendered person whose cameras.json is off by 4 mm /
// 0.3 deg per camera.
void SynthesizeNoisyPerson(const std::filesystem::path& cap, int resolution) {
  std::filesystem::remove_all(cap);
  SynthOptions synth;
  synth.seed = 1002;
  synth.resolution = resolution;
  synth.supersample = 1;
  synth.person.subdivisions = 1;
  synth.calib_noise_mm = 4;
  synth.calib_noise_deg = 0.3;
  SynthesizeCapture(&BundledBody(), synth, cap);
}

TEST(CoarseStage, ARefinedRigIsWhatTheDepthsAndLaterStagesUse) {
  const auto cap = std::filesystem::temp_directory_path() /
                   ("ds_coarse_noisy_" + std::to_string(::getpid()));
  SynthesizeNoisyPerson(cap, 320);
  Capture capture = ReadCapture(cap);
  const Rig given = capture.UndistortedRig();
  const auto work = cap / "work";
  CoarseOptions options;
  options.hull.voxel_m = 0.01;
  options.body.enabled = false;
  options.refine_rounds = 1;
  const CoarseResult refined = RunCoarse(capture, work, options);
  ASSERT_TRUE(std::filesystem::exists(RefinedCamerasPath(work)));
  // How well it refines is rig_refinement_test's; here, that it moved.
  EXPECT_GT(EvaluateRig(refined.rig, given).max_rotation_deg, 0.05);
  const TriangleMesh mesh = ReadMesh(work / "coarse.ply");
  const Camera& first = refined.rig.cameras[0];
  EXPECT_LT(DepthDifference(work, first, mesh), 1e-6);
  EXPECT_GT(DepthDifference(work, given.cameras[0], mesh), 0.05);
  // What the later stages read.
  ASSERT_TRUE(UseRefinedRig(RefinedCamerasPath(work), &capture));
  EXPECT_LT((capture.UndistortedRig().cameras[0].R - first.R).norm(), 1e-12);

  // Run again keeping the given rig: no stale refined rig is left.
  options.refine_rig = false;
  const CoarseResult kept = RunCoarse(capture, work, options);
  EXPECT_FALSE(std::filesystem::exists(RefinedCamerasPath(work)));
  EXPECT_EQ((kept.rig.cameras[0].R - given.cameras[0].R).norm(), 0);
  EXPECT_LT(
      DepthDifference(work, given.cameras[0], ReadMesh(work / "coarse.ply")),
      1e-6);
  std::filesystem::remove_all(cap);
}

TEST(CoarseStage, TheRigIsRefinedAtTheMatchingResolution) {
  const auto cap = std::filesystem::temp_directory_path() /
                   ("ds_coarse_half_" + std::to_string(::getpid()));
  SynthesizeNoisyPerson(cap, 640);
  const Capture capture = ReadCapture(cap);
  const Rig given = capture.UndistortedRig();
  const Rig truth = ReadCamerasJson(cap / "gt" / "cameras_true.json");
  CoarseOptions options;
  options.hull.voxel_m = 0.01;
  options.body.enabled = false;
  options.write_pair_maps = false;
  options.mvs.scale = 0.5;  // matched at 320 px, as a 4K capture at 1024
  options.refinement_side_px = 320;
  const auto work = cap / "work";
  const CoarseResult result = RunCoarse(capture, work, options);
  // The refinement saw the images at 320 px (its pixel bounds are that
  // resolution's); the rig it returns is at the full size.
  const nlohmann::json info =
      nlohmann::json::parse(ReadFile(work / "coarse.json"));
  ASSERT_TRUE(info.contains("rig_refinement"));
  EXPECT_EQ(info["rig_refinement"]["image_size"],
            nlohmann::json::array({320, 320}));
  EXPECT_EQ(result.rig.cameras[0].width, 640);
  // Measured: 0.299 deg from the truth as given, 0.230 refined (0.77 x; this
  // small, plainly rendered person pins the rig no better at full size:
  // 0.231 with one round at 640 px).
  EXPECT_LT(EvaluateRig(result.rig, truth).mean_rotation_deg,
            0.85 * EvaluateRig(given, truth).mean_rotation_deg);
  std::filesystem::remove_all(cap);
}

// Dense tracks that connect too few view pairs and do not fit the given rig
// (here made so by a correlation bound few alignments reach; on people at
// 1024^2, a rig 0.3 deg off): a round of SIFT matches starts the
// refinement, and is kept because more pixels then agree. The same capture
// with exact cameras also connects too few pairs, but its tracks fit: no
// SIFT round, the rig is kept.
TEST(CoarseStage, TooFewDenseTracksStartTheRefinementFromFeatures) {
  const auto cap = std::filesystem::temp_directory_path() /
                   ("ds_coarse_features_" + std::to_string(::getpid()));
  SynthesizeNoisyPerson(cap, 640);
  const Rig truth = ReadCamerasJson(cap / "gt" / "cameras_true.json");
  CoarseOptions options;
  options.hull.voxel_m = 0.01;
  options.body.enabled = false;
  options.write_pair_maps = false;
  options.refinement.min_correlation = 0.99;
  std::vector<std::string> messages;
  options.progress = [&](const std::string& m) { messages.push_back(m); };
  auto said = [&](const std::string& text) {
    for (const std::string& m : messages)
      if (m.find(text) != std::string::npos) return true;
    return false;
  };
  const auto work = cap / "work";
  {
    const Capture capture = ReadCapture(cap);
    const Rig given = capture.UndistortedRig();
    const CoarseResult result = RunCoarse(capture, work, options);
    EXPECT_TRUE(said("matching SIFT features first"));
    const nlohmann::json info =
        nlohmann::json::parse(ReadFile(work / "coarse.json"));
    EXPECT_TRUE(info.at("rig_refinement").at("feature_round").get<bool>());
    EXPECT_TRUE(info.at("rig_refinement").at("used").get<bool>());
    // Measured: 40 % of the pixels consistent (31 % with the given rig at
    // the test scale, 32 % at the full scale without the SIFT round); mean
    // rotation error 0.299 -> 0.270 deg.
    EXPECT_GT(ConsistentShareOf(info), 0.36);
    EXPECT_LT(EvaluateRig(result.rig, truth).mean_rotation_deg,
              0.95 * EvaluateRig(given, truth).mean_rotation_deg);
  }
  // Exact cameras: 5 view pairs connected, epipolar median 0.09 px.
  std::filesystem::copy_file(cap / "gt" / "cameras_true.json",
                             cap / "cameras.json",
                             std::filesystem::copy_options::overwrite_existing);
  messages.clear();
  const Capture exact = ReadCapture(cap);
  const CoarseResult kept = RunCoarse(exact, work, options);
  EXPECT_FALSE(said("SIFT"));
  EXPECT_FALSE(std::filesystem::exists(RefinedCamerasPath(work)));
  EXPECT_EQ((kept.rig.cameras[0].R - truth.cameras[0].R).norm(), 0);
  std::filesystem::remove_all(cap);
}

}  // namespace
}  // namespace diffustereo
