#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <Eigen/Geometry>
#include <chrono>
#include <fstream>
#include <iostream>
#include <opencv2/imgproc.hpp>
#include <thread>

#include "diffustereo/geometry/primitives.h"
#include "diffustereo/render/ray_caster.h"
#include "diffustereo/stereo/classical.h"
#include "diffustereo/stereo/distributed.h"
#include "diffustereo/stereo/inference.h"
#include "diffustereo/stereo/inference_testing.h"
#include "diffustereo/stereo/model.h"
#include "diffustereo/stereo/photo_gate.h"
#include "diffustereo/stereo/stereo_stage.h"
#include "diffustereo/stereo/trainer.h"
#include "diffustereo/stereo/training.h"
#include "diffustereo/synth/test_scene.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/testing.h"

namespace diffustereo {
namespace {

// A textured plane seen by two cameras 20 degrees apart; the coarse depth is
// a second plane `offset` metres nearer, tilted by `tilt`.
// A textured plane seen by m and its neighbour n 20 degrees away, with a
// coarse plane `offset` m off and tilted; `third_view`: also the camera 20
// degrees on m's other side, added as the pair's third view.
PairData PlanePair(double offset, double tilt, int width = 160,
                   int height = 128, bool third_view = false) {
  RingRigOptions ring;
  ring.num_cameras = 18;  // 20 degrees apart
  ring.width = width;
  ring.height = height;
  ring.radius_m = 2.0;
  ring.height_m = ring.target.y();
  ring.fov_deg = 30;
  const Rig rig = MakeRingRig(ring);
  const Camera& m = rig.cameras[0];
  const Camera& n = rig.cameras[1];
  const Eigen::Vector3d centre = ring.target + Eigen::Vector3d(0.1, 0, 0);
  const Eigen::Vector3d normal = Eigen::Vector3d(0.15, 0, 1).normalized();
  const Eigen::Vector3d u = Eigen::Vector3d::UnitY().cross(normal).normalized();
  const Eigen::Vector3d v = normal.cross(u);
  const TriangleMesh plane = MakeRectangle(centre, u, v, 1.5, 1.5);
  TestSceneOptions scene_options;
  scene_options.texture_scale_m = 0.03;
  scene_options.light = normal;
  const Camera& o = rig.cameras[17];
  const TestScene scene =
      third_view ? RenderTestScene({{m, n, o}}, plane, scene_options)
                 : RenderTestScene({{m, n}}, plane, scene_options);
  RenderOptions render;
  render.normals = render.ids = false;
  const Eigen::Vector3d tilted =
      (normal + Eigen::Vector3d(0, tilt, 0)).normalized();
  const TriangleMesh coarse_plane = MakeRectangle(
      centre + offset * normal,
      Eigen::Vector3d::UnitY().cross(tilted).normalized(),
      tilted.cross(Eigen::Vector3d::UnitY().cross(tilted).normalized()), 1.6,
      1.6);
  const RayCaster coarse_caster(coarse_plane);
  const cv::Mat coarse = coarse_caster.Render(m, render).depth_m;
  PairData pair =
      MakePairData(m, n, scene.images[0], scene.images[1], cv::Mat(), coarse,
                   scene.depth_m[0], scene.depth_m[1]);
  if (third_view)
    AddThirdView(o, scene.images[2], coarse_caster.Render(o, render).depth_m,
                 &pair);
  return pair;
}

StereoModelConfig TinyConfig(const std::string& method = "diffusion") {
  StereoModelConfig c;
  c.method = method;
  c.base_channels = 6;
  c.levels = 2;
  c.global_channels = 2;
  c.global_size = 32;
  c.time_dim = 8;
  c.T = 10;
  c.residual_scale_px = 8;
  c.feature_channels = 4;
  c.corr_radius = 1;
  c.corr_spacings_px = {1.0, 3.0};
  return c;
}

// Small patches, a high constant learning rate: a few steps move weights.
TrainOptions QuickTrainOptions() {
  TrainOptions o;
  o.patch = 32;
  o.batch = 2;
  o.learning_rate = 1e-2;
  o.warmup_steps = 0;
  return o;
}

TEST(StereoPair, GroundTruthResidualGivesGroundTruthDepth) {
  const PairData pair = PlanePair(0.02, 0.0);
  ASSERT_GT(cv::countNonZero(pair.gt_weight), 10000);
  const PairRefinement coarse =
      FinishRefinement(pair, cv::Mat::zeros(pair.valid.size(), CV_32F));
  const PairRefinement exact = FinishRefinement(pair, pair.gt_residual);
  const PairData truth = PlanePair(0.0, 0.0);  // coarse == GT
  double coarse_err = 0, exact_err = 0;
  int n = 0;
  for (int y = 0; y < pair.valid.rows; ++y)
    for (int x = 0; x < pair.valid.cols; ++x) {
      if (!pair.gt_weight.at<uint8_t>(y, x)) continue;
      const double gt = truth.coarse_depth.at<float>(y, x);
      coarse_err += std::abs(coarse.depth.at<float>(y, x) - gt);
      exact_err = std::max(
          exact_err,
          static_cast<double>(std::abs(exact.depth.at<float>(y, x) - gt)));
      ++n;
    }
  EXPECT_GT(coarse_err / n, 0.015);
  EXPECT_LT(exact_err, 2e-4);
}

// Median |refined - GT| residual (px) over matched pixels, and their count.
std::pair<double, size_t> MatchedResidualError(const PairData& pair,
                                               const PairRefinement& r,
                                               const cv::Mat& matched) {
  std::vector<double> errors;
  for (int y = 8; y < pair.valid.rows - 8; ++y)
    for (int x = 8; x < pair.valid.cols - 8; ++x)
      if (pair.gt_weight.at<uint8_t>(y, x) && matched.at<uint8_t>(y, x))
        errors.push_back(std::abs(r.residual_px.at<float>(y, x) -
                                  pair.gt_residual.at<float>(y, x)));
  if (errors.empty()) return {1e9, 0};
  std::nth_element(errors.begin(), errors.begin() + errors.size() / 2,
                   errors.end());
  return {errors[errors.size() / 2], errors.size()};
}

TEST(Classical, RecoversSubPixelShiftOnTexturedPlane) {
  const PairData pair = PlanePair(0.02, 0.0, 320, 256);
  cv::Mat matched;
  const auto [median, count] = MatchedResidualError(
      pair, RefineClassical(pair, ClassicalOptions{}, &matched), matched);
  ASSERT_GT(count, 5000u);
  // The coarse plane is a few pixels off; the matcher finds it sub-pixel.
  double mean_gt = cv::mean(cv::abs(pair.gt_residual), pair.gt_weight)[0];
  EXPECT_GT(mean_gt, 1.5);
  EXPECT_LT(median, 0.1);
}

TEST(Classical, CoarseToFineFindsWhatTheFullSearchFinds) {
  // The coarse plane 2 cm off, found by the half-size pass and sharpened at
  // full size (a first pass under ~240 px has too few labels to find it).
  const PairData pair = PlanePair(0.02, 0.0, 640, 512);
  ClassicalOptions full, staged;
  full.coarse_side_px = 1024;
  staged.coarse_side_px = 320;
  cv::Mat matched_full, matched_staged;
  const auto [full_err, full_n] = MatchedResidualError(
      pair, RefineClassical(pair, full, &matched_full), matched_full);
  const auto [staged_err, staged_n] = MatchedResidualError(
      pair, RefineClassical(pair, staged, &matched_staged), matched_staged);
  // Measured: full search 0.129 px median on 294.6 k pixels, coarse to fine
  // 0.113 px on 292.0 k.
  EXPECT_LT(full_err, 0.16);
  EXPECT_LT(staged_err, 0.16);
  EXPECT_GT(staged_n, 0.95 * full_n);
  staged.fine_band_m = 0;
  EXPECT_THROW(staged.Check(), Error);
}

TEST(Classical, UpsampledDepthIsBilinearOnSurfacesAndNeverAcrossEdges) {
  // Left: a ramp at 1 m; right: a step to 2 m; one hole.
  cv::Mat depth(4, 8, CV_32F);
  for (int y = 0; y < 4; ++y)
    for (int x = 0; x < 8; ++x)
      depth.at<float>(y, x) = x < 4 ? 1.0f + 0.001f * x : 2.0f;
  depth.at<float>(0, 7) = 0;
  const cv::Mat up = UpsampleDepth(depth, cv::Size(32, 16), 0.01);
  for (int y = 0; y < 16; ++y)
    for (int x = 0; x < 32; ++x) {
      const float d = up.at<float>(y, x);
      // Source coordinate of the pixel's centre.
      const double u = std::clamp((x + 0.5) / 4 - 0.5, 0.0, 7.0);
      if (u <= 3) {
        EXPECT_NEAR(d, 1.0 + 0.001 * u, 1e-6) << x << "," << y;
      } else if (u >= 4 && !(y < 4 && x >= 26)) {
        EXPECT_FLOAT_EQ(d, 2.0f) << x << "," << y;
      } else if (u > 3 && u < 4) {
        // Between the surfaces: the nearest one's depth, nothing between.
        EXPECT_TRUE(std::abs(d - 2.0f) < 1e-6 ||
                    std::abs(d - (1.0f + 0.003f)) < 1e-6)
            << d;
      }
    }
  // The hole stays a hole where it is the nearest sample.
  EXPECT_EQ(up.at<float>(0, 31), 0.0f);
}

TEST(StereoModel, SaveLoadRoundTripAndRefusals) {
  StereoModelConfig config = TinyConfig();
  config.trained_on = {{"captures", 3}};
  const StereoModel model = StereoModel::Create(config, 1);
  EXPECT_GT(model.NumParameters(), 1000);
  const fs::path path = TestDir() / "model.dsm";
  model.Save(path);
  const StereoModel loaded = StereoModel::Load(path);
  EXPECT_EQ(loaded.NumParameters(), model.NumParameters());
  EXPECT_EQ(loaded.config().trained_on["captures"].get<int>(), 3);
  const PairData pair = PlanePair(0.01, 0.0, 64, 64);
  const cv::Mat y = cv::Mat::zeros(64, 64, CV_32F);
  EXPECT_EQ(cv::norm(PredictY0(model, pair, y, 5, 0),
                     PredictY0(loaded, pair, y, 5, 0), cv::NORM_INF),
            0.0);

  const std::string bytes = ReadFile(path);
  auto expect_refused = [&](const std::string& data,
                            const std::string& needle) {
    const fs::path bad = TestDir("bad") / "bad.dsm";
    WriteFileAtomic(bad, data);
    try {
      StereoModel::Load(bad);
      FAIL() << "accepted: " << needle;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(bad.string()), std::string::npos);
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos)
          << e.what();
    }
  };
  expect_refused("not a model at all, just text", "bad magic");
  expect_refused(bytes.substr(0, bytes.size() - 100), "truncated");
  std::string corrupt = bytes;
  corrupt[corrupt.size() - 10] ^= 0x55;
  expect_refused(corrupt, "checksum");
  // A header that describes another architecture (wider net) for the same
  // weights: refused on the first tensor whose shape differs.
  std::string other = bytes;
  const std::string from = "\"base_channels\":6", to = "\"base_channels\":7";
  const size_t at = other.find(from);
  ASSERT_NE(at, std::string::npos);
  other.replace(at, from.size(), to);
  expect_refused(other, "expects");
  std::string version = bytes;
  version[8] = 9;
  expect_refused(version, "version");
}

TEST(StereoModel, TiledInferenceEqualsWholeImage) {
  StereoModel model = StereoModel::Create(TinyConfig(), 2);
  const PairData pair = PlanePair(0.02, 0.1, 200, 150);
  // A few training steps make the head non-zero.
  StereoTrainer trainer(&model, QuickTrainOptions());
  for (int i = 0; i < 3; ++i) trainer.Step({&pair}, i, i);
  cv::Mat y(pair.valid.size(), CV_32F);
  cv::randn(y, 0, 1);
  const cv::Mat whole = PredictY0(model, pair, y, 7, 0);
  const cv::Mat tiled = PredictY0(model, pair, y, 7, 64);
  ASSERT_GT(cv::norm(whole, cv::NORM_INF), 1e-3);  // not trivially zero
  EXPECT_LT(cv::norm(whole, tiled, cv::NORM_INF), 1e-4);
}

TEST(StereoModel, TinyModelOverfitsOnePair) {
  StereoModel model = StereoModel::Create(TinyConfig(), 3);
  const PairData pair = PlanePair(0.02, 0.1, 128, 96);
  TrainOptions options;
  options.patch = 32;
  options.batch = 3;
  options.learning_rate = 4e-3;
  options.warmup_steps = 10;
  StereoTrainer trainer(&model, options);
  const auto start = std::chrono::steady_clock::now();
  double first = 0, last = 0;
  const int steps = 250;
  for (int i = 0; i < steps; ++i) {
    const double loss = trainer.Step({&pair}, 100 + i, i).loss;
    if (i < 3) first += loss / 3;
    if (i >= steps - 20) last += loss / 20;
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count();
  // Time is reported, not asserted (benchmarks measure speed).
  RecordProperty("train_seconds", std::to_string(seconds));
  EXPECT_LT(last, first / 10) << "first " << first << " last " << last;
  // And the reverse process moves the flow towards the ground truth.
  InferenceOptions inference;
  inference.steps = 10;
  const PairRefinement r = RefineWithModel(model, pair, inference);
  const double before = cv::mean(cv::abs(pair.gt_residual), pair.gt_weight)[0];
  const double after =
      cv::mean(cv::abs(r.residual_px - pair.gt_residual), pair.gt_weight)[0];
  EXPECT_LT(after, 0.3 * before);
}

TEST(StereoModel, OldModelFilesLoadWithoutMatchingEvidence) {
  // The first bundled models have no feature net and no correlation inputs.
  StereoModelConfig config = TinyConfig();
  config.feature_channels = 0;
  const StereoModel model = StereoModel::Create(config, 5);
  nlohmann::json j = config.ToJson();
  j.erase("feature_channels");
  j.erase("corr_radius");
  j.erase("corr_spacings_px");
  const StereoModelConfig parsed = StereoModelConfig::FromJson(j, "old");
  EXPECT_EQ(parsed.feature_channels, 0);
  EXPECT_EQ(parsed.CorrelationChannels(), 0);
  const StereoModel with = StereoModel::Create(TinyConfig(), 5);
  EXPECT_GT(with.NumParameters(), model.NumParameters());
}

TEST(StereoModel, CorrelationPeaksAtTheTrueMatch) {
  // Even untrained, the features are local descriptors: at the ground-truth
  // residual the zero offset correlates best, and sampling at residual r
  // with offset o equals sampling at r + o with offset 0.
  StereoModelConfig config = TinyConfig();
  config.feature_channels = 8;
  config.corr_radius = 1;
  config.corr_spacings_px = {3.0};
  const StereoModel model = StereoModel::Create(config, 11);
  const PairData pair = PlanePair(0.02, 0.1, 160, 128);
  const std::vector<double> offsets = CorrelationOffsetsPx(config);
  ASSERT_EQ(offsets, (std::vector<double>{0.0, -3.0, 3.0}));
  const std::vector<cv::Mat> c = CorrelationMaps(model, pair, pair.gt_residual);
  ASSERT_EQ(c.size(), 3u);
  cv::Mat inner;
  cv::erode(pair.gt_weight, inner, cv::Mat(), cv::Point(-1, -1), 8);
  ASSERT_GT(cv::countNonZero(inner), 2000);
  int best_at_zero = 0, n = 0;
  for (int y = 0; y < inner.rows; ++y)
    for (int x = 0; x < inner.cols; ++x) {
      if (!inner.at<uint8_t>(y, x)) continue;
      ++n;
      const float z = c[0].at<float>(y, x);
      best_at_zero += z > c[1].at<float>(y, x) && z > c[2].at<float>(y, x);
    }
  EXPECT_GT(best_at_zero, 0.8 * n);
  EXPECT_GT(cv::mean(c[0], inner)[0], 0.9);
  const cv::Mat shifted = pair.gt_residual + 3.0f;
  const std::vector<cv::Mat> d = CorrelationMaps(model, pair, shifted);
  EXPECT_LT(cv::norm(c[2], d[0], cv::NORM_INF, inner), 1e-4);
}

TEST(StereoModel, ZnccPeaksAtTheTrueMatchAndIsZeroOnFlatImages) {
  // Classical evidence: ~1 at the ground-truth residual on texture, lower
  // 3 px away, and no signal where the image is flat.
  StereoModelConfig config = TinyConfig();
  config.feature_channels = 0;
  config.zncc_window = 5;
  config.corr_radius = 1;
  config.corr_spacings_px = {3.0};
  const StereoModel model = StereoModel::Create(config, 11);
  PairData pair = PlanePair(0.02, 0.1, 160, 128);
  const std::vector<cv::Mat> c = CorrelationMaps(model, pair, pair.gt_residual);
  ASSERT_EQ(c.size(), 3u);
  cv::Mat inner;
  cv::erode(pair.gt_weight, inner, cv::Mat(), cv::Point(-1, -1), 8);
  ASSERT_GT(cv::countNonZero(inner), 2000);
  EXPECT_GT(cv::mean(c[0], inner)[0], 0.9);
  EXPECT_LT(cv::mean(c[1], inner)[0], 0.6);
  EXPECT_LT(cv::mean(c[2], inner)[0], 0.6);
  pair.image_m.setTo(cv::Scalar(90, 90, 90));
  pair.image_n.setTo(cv::Scalar(90, 90, 90));
  for (const cv::Mat& map : CorrelationMaps(model, pair, pair.gt_residual))
    EXPECT_LT(cv::norm(map, cv::NORM_INF), 2e-3);
  // More inputs, same network otherwise; the file keeps the setting.
  const StereoModelConfig parsed =
      StereoModelConfig::FromJson(config.ToJson(), "zncc");
  EXPECT_EQ(parsed.zncc_window, 5);
  EXPECT_EQ(parsed.CorrelationChannels(), 3);
  config.zncc_window = 4;
  EXPECT_THROW(config.Check(), Error);
}

StereoModelConfig TinyCostNetConfig() {
  StereoModelConfig c = TinyConfig("costnet");
  c.feature_channels = 0;
  c.zncc_window = 5;
  c.cost_radius = 12;
  c.cost_step_px = 0.5;
  return c;
}

// Median |decoded - GT| residual (px) over textured inner pixels.
double MedianResidualError(const PairData& pair, const PairRefinement& r) {
  cv::Mat inner;
  cv::erode(pair.gt_weight, inner, cv::Mat(), cv::Point(-1, -1), 8);
  std::vector<double> e;
  for (int y = 0; y < inner.rows; ++y)
    for (int x = 0; x < inner.cols; ++x)
      if (inner.at<uint8_t>(y, x))
        e.push_back(std::abs(r.residual_px.at<float>(y, x) -
                             pair.gt_residual.at<float>(y, x)));
  if (e.empty()) return 1e9;
  std::nth_element(e.begin(), e.begin() + e.size() / 2, e.end());
  return e[e.size() / 2];
}

TEST(CostNet, UntrainedItIsTheZnccWinnerAndItSavesAndTiles) {
  // The logits start as gain x the ZNCC curve, so an untrained costnet is
  // winner-take-all over the labels with a sub-label mean around the peak.
  const StereoModelConfig config = TinyCostNetConfig();
  const StereoModel model = StereoModel::Create(config, 4);
  const PairData pair = PlanePair(0.06, 0.1, 160, 128);
  const double coarse = cv::mean(cv::abs(pair.gt_residual), pair.gt_weight)[0];
  ASSERT_GT(coarse, 2.0);  // measured 2.58 px, inside the +-6 px labels
  InferenceOptions inference;
  inference.min_confidence = 0;
  const PairRefinement r = RefineWithModel(model, pair, inference);
  ASSERT_FALSE(r.confidence.empty());
  EXPECT_LT(MedianResidualError(pair, r), 0.2);  // measured 0.056 px
  // The curve has one channel per label around the coarse flow.
  EXPECT_EQ(
      CorrelationMaps(model, pair, cv::Mat::zeros(pair.valid.size(), CV_32F))
          .size(),
      25u);
  // Tiles agree with the whole image, and a saved model gives the same.
  inference.tile = 64;
  const PairRefinement tiled = RefineWithModel(model, pair, inference);
  EXPECT_LT(cv::norm(r.residual_px, tiled.residual_px, cv::NORM_INF), 1e-4);
  const fs::path path = TestDir("costnet") / "costnet.dsm";
  model.Save(path);
  const StereoModel loaded = StereoModel::Load(path);
  EXPECT_EQ(loaded.config().method, "costnet");
  EXPECT_EQ(loaded.config().cost_radius, 12);
  EXPECT_EQ(WeightDistance(model, loaded), 0.0);
  // A high confidence bar keeps the coarse flow everywhere.
  inference.min_confidence = 1.0;
  const PairRefinement none = RefineWithModel(model, pair, inference);
  EXPECT_EQ(cv::countNonZero(none.residual_px != 0), 0);
  StereoModelConfig bad = config;
  bad.feature_channels = 4;
  EXPECT_THROW(bad.Check(), Error);
  bad = config;
  bad.zncc_window = 0;
  EXPECT_THROW(bad.Check(), Error);
  bad = config;
  bad.cost_radius = 0;
  EXPECT_THROW(bad.Check(), Error);
}

TEST(CostNet, AThirdViewDecidesWhereTheNeighbourCannot) {
  PairData pair = PlanePair(0.06, 0.1, 160, 128, /*third_view=*/true);
  // Where o sees the point for a residual r along e in n: flow_o + r step_o,
  // against o's flow of the true depth.
  const PairMaps gt_o = ComputePairMaps(
      pair.m, pair.o, FinishRefinement(pair, pair.gt_residual).depth);
  cv::Mat inner;
  cv::erode(pair.gt_weight & pair.seen_o, inner, cv::Mat(), cv::Point(-1, -1),
            8);
  ASSERT_GT(cv::countNonZero(inner), 2000);
  double worst = 0;
  for (int y = 0; y < inner.rows; ++y)
    for (int x = 0; x < inner.cols; ++x) {
      if (!inner.at<uint8_t>(y, x)) continue;
      const cv::Vec2f q =
          pair.flow_o.at<cv::Vec2f>(y, x) +
          pair.gt_residual.at<float>(y, x) * pair.step_o.at<cv::Vec2f>(y, x);
      const cv::Vec2f d = q - gt_o.flow.at<cv::Vec2f>(y, x);
      worst = std::max(worst, std::hypot<double>(d[0], d[1]));
    }
  EXPECT_LT(worst, 0.02);  // measured 0.004 px: o's labels are linear in r
  // n shows nothing (flat): a one-view costnet keeps about the coarse flow,
  // a two-view one finds the depth in o.
  pair.image_n.setTo(cv::Scalar(90, 90, 90));
  StereoModelConfig config = TinyCostNetConfig();
  InferenceOptions inference;
  inference.min_confidence = 0;
  const double one = MedianResidualError(
      pair, RefineWithModel(StereoModel::Create(config, 4), pair, inference));
  config.cost_views = 2;
  const StereoModel two = StereoModel::Create(config, 4);
  const double both =
      MedianResidualError(pair, RefineWithModel(two, pair, inference));
  EXPECT_GT(one, 1.0);   // measured 5.19 px
  EXPECT_LT(both, 0.2);  // measured 0.065 px
  // Where the coarse surfaces say o does not see the point, its curve is
  // not used; a pair without a third view reads no evidence from it.
  PairData unseen = pair;
  unseen.seen_o = cv::Mat::zeros(pair.valid.size(), CV_8U);
  EXPECT_GT(
      MedianResidualError(unseen, RefineWithModel(two, unseen, inference)),
      1.0);  // measured 5.19 px
  // The file keeps the setting.
  const fs::path path = TestDir("costnet_two") / "costnet.dsm";
  two.Save(path);
  const StereoModel loaded = StereoModel::Load(path);
  EXPECT_EQ(loaded.config().cost_views, 2);
  EXPECT_EQ(WeightDistance(two, loaded), 0.0);
  config.cost_views = 3;
  EXPECT_THROW(config.Check(), Error);
}

TEST(CostNet, LearnsWhatTheZnccWinnerGetsWrong) {
  // Ground truth 2 px (4 labels) from where the images match best: the
  // untrained net follows the images, training moves it to the labels.
  PairData pair = PlanePair(0.06, 0.1, 128, 96);
  pair.gt_residual += 2.0f;
  StereoModel model = StereoModel::Create(TinyCostNetConfig(), 6);
  InferenceOptions inference;
  inference.min_confidence = 0;
  const double before =
      MedianResidualError(pair, RefineWithModel(model, pair, inference));
  TrainOptions options = QuickTrainOptions();
  StereoTrainer trainer(&model, options);
  for (int i = 0; i < 160; ++i) trainer.Step({&pair}, 200 + i, i);
  const double after =
      MedianResidualError(pair, RefineWithModel(model, pair, inference));
  // Measured 1.99 -> 0.24 px after 160 steps.
  EXPECT_GT(before, 1.8);
  EXPECT_LT(after, 0.5) << "before " << before;
  // Unmatched pixels weigh more: the same patches with part of the pair
  // marked unmatched give another loss.
  PairData marked = pair;
  marked.serial += 1000000;
  marked.unmatched = cv::Mat::zeros(marked.valid.size(), CV_8U);
  marked.unmatched.colRange(0, 64).setTo(255);
  StereoTrainer a(&model, options), b(&model, options);
  EXPECT_NE(a.ValidationLoss({&pair}, 9, 4)[0],
            b.ValidationLoss({&marked}, 9, 4)[0]);
}

TEST(CostNet, TheStageKeepsTheClassicalMatchesAndTheNetDecidesTheRest) {
  const StereoModel model = StereoModel::Create(TinyCostNetConfig(), 4);
  const PairData pair = PlanePair(0.06, 0.1, 160, 128);
  StereoStageOptions options;
  options.method = StereoMethod::kCostNet;
  options.inference.min_confidence = 0;
  cv::Mat matched;
  const PairRefinement classical =
      RefineClassical(pair, options.classical, &matched);
  const PairRefinement net = RefineWithModel(model, pair, options.inference);
  const PairRefinement both = RefinePair(pair, &model, options);
  const cv::Mat rest = pair.valid & ~matched;
  ASSERT_GT(cv::countNonZero(matched), 1000);
  ASSERT_GT(cv::countNonZero(rest), 100);
  EXPECT_EQ(
      cv::norm(both.residual_px, classical.residual_px, cv::NORM_INF, matched),
      0.0);
  EXPECT_EQ(cv::norm(both.residual_px, net.residual_px, cv::NORM_INF, rest),
            0.0);
  options.costnet_keeps_classical = false;
  EXPECT_EQ(cv::norm(RefinePair(pair, &model, options).residual_px,
                     net.residual_px, cv::NORM_INF),
            0.0);
}

TEST(Training, LearningRateWarmsUpThenDecaysToTheFloor) {
  StereoModel model = StereoModel::Create(TinyConfig(), 1);
  TrainOptions options;
  options.learning_rate = 1e-3;
  options.warmup_steps = 100;
  options.total_steps = 1100;
  options.final_lr_fraction = 0.1;
  StereoTrainer trainer(&model, options);
  EXPECT_NEAR(trainer.LearningRate(0), 1e-5, 1e-12);
  EXPECT_NEAR(trainer.LearningRate(49), 5e-4, 1e-12);
  EXPECT_NEAR(trainer.LearningRate(100), 1e-3, 1e-12);
  EXPECT_NEAR(trainer.LearningRate(600), 0.55e-3, 1e-9);  // half-way cosine
  EXPECT_NEAR(trainer.LearningRate(1100), 1e-4, 1e-12);
  EXPECT_NEAR(trainer.LearningRate(5000), 1e-4, 1e-12);
  EXPECT_GT(trainer.LearningRate(300), trainer.LearningRate(400));
}

TEST(Training, EmaTrailsTheWeightsAndValidationIsDeterministic) {
  StereoModel model = StereoModel::Create(TinyConfig(), 4);
  const PairData pair = PlanePair(0.02, 0.1, 128, 96);
  TrainOptions options = QuickTrainOptions();
  options.ema_decay = 0.9;
  StereoTrainer trainer(&model, options);
  const std::vector<double> v0 = trainer.ValidationLoss({&pair}, 9, 4);
  ASSERT_EQ(v0.size(), static_cast<size_t>(kTimeBands));
  EXPECT_EQ(v0, trainer.ValidationLoss({&pair}, 9, 4));  // same patches
  for (int i = 0; i < 30; ++i) trainer.Step({&pair}, i, i);
  // Some weight moved; the average moved less than the weights themselves.
  const StereoModel start = StereoModel::Create(TinyConfig(), 4);
  const double moved_w = WeightDistance(model, start);
  const double moved_ema = WeightDistance(trainer.ema(), start);
  EXPECT_GT(moved_ema, 0);
  EXPECT_LT(moved_ema, moved_w);
  EXPECT_GT(WeightDistance(trainer.ema(), model), 0);
  EXPECT_NE(v0, trainer.ValidationLoss({&pair}, 9, 4));  // EMA changed
}

// A TCP port nobody listens on now (the kernel's pick).
int FreePort() {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = 0;
  socklen_t len = sizeof(a);
  if (bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a)) != 0 ||
      getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len) != 0)
    return 29500;
  close(fd);
  return ntohs(a.sin_port);
}

TEST(Distributed, TwoRanksStepLikeOneProcessWithTheCombinedBatch) {
  const PairData pair_a = PlanePair(0.02, 0.1, 128, 96);
  const PairData pair_b = PlanePair(-0.015, -0.05, 128, 96);
  const std::vector<const PairData*> pairs = {&pair_a, &pair_b};
  const int steps = 3;
  // One process, two micro-batches a step.
  StereoModel alone = StereoModel::Create(TinyConfig(), 5);
  {
    TrainOptions o = QuickTrainOptions();
    o.accumulate = 2;
    StereoTrainer trainer(&alone, o);
    for (int i = 0; i < steps; ++i) trainer.Step(pairs, 40 + i, i);
  }
  // Two ranks (threads here; processes in the CLI test), one each.
  std::vector<StereoModel> ranks;
  for (int r = 0; r < 2; ++r)
    ranks.push_back(StereoModel::Create(TinyConfig(), 5));
  std::vector<double> losses(2);
  std::vector<std::string> errors(2);
  DistributedOptions d;
  d.world_size = 2;
  d.master_port = FreePort();
  d.timeout_s = 60;
  std::vector<std::thread> threads;
  for (int r = 0; r < 2; ++r)
    threads.emplace_back([&, r] {
      try {
        DistributedOptions mine = d;
        mine.rank = r;
        DistributedGroup group(mine);
        TrainOptions o = QuickTrainOptions();
        o.group = &group;
        StereoTrainer trainer(&ranks[r], o);
        for (int i = 0; i < steps; ++i)
          losses[r] = trainer.Step(pairs, 40 + i, i).loss;
      } catch (const std::exception& e) {
        errors[r] = e.what();
      }
    });
  for (std::thread& t : threads) t.join();
  ASSERT_EQ(errors, std::vector<std::string>(2)) << errors[0] << errors[1];
  const StereoModel start = StereoModel::Create(TinyConfig(), 5);
  const double moved = WeightDistance(alone, start);
  ASSERT_GT(moved, 1e-2);  // the steps changed the weights
  // Same weights on both ranks, and within 1e-5 of the combined batch's.
  EXPECT_EQ(WeightDistance(ranks[0], ranks[1]), 0);
  EXPECT_EQ(losses[0], losses[1]);  // the loss is averaged over the ranks
  EXPECT_LT(WeightDistance(alone, ranks[0], /*largest=*/true), 1e-5);
  // A single rank of the two alone takes different steps (its own batch).
  StereoModel half = StereoModel::Create(TinyConfig(), 5);
  StereoTrainer trainer(&half, QuickTrainOptions());
  for (int i = 0; i < steps; ++i) trainer.Step(pairs, 40 + i, i);
  EXPECT_GT(WeightDistance(half, ranks[0]), 1e-3);
}

TEST(Distributed, ARankThatNeverJoinsIsAClearError) {
  DistributedOptions d;
  d.world_size = 2;
  d.rank = 0;
  d.master_port = FreePort();
  d.timeout_s = 1.5;
  try {
    DistributedGroup group(d);
    FAIL() << "joined without rank 1";
  } catch (const Error& e) {
    EXPECT_TRUE(std::string(e.what()).find("could not join") !=
                std::string::npos)
        << e.what();
  }
}

TEST(Distributed, OptionsComeFromTheSlurmEnvironment) {
  setenv("SLURM_NTASKS", "4", 1);
  setenv("SLURM_PROCID", "3", 1);
  setenv("SLURM_LAUNCH_NODE_IPADDR", "10.1.2.3", 1);
  setenv("SLURM_JOB_ID", "123456", 1);
  const DistributedOptions o = DistributedFromEnvironment({});
  for (const char* v : {"SLURM_NTASKS", "SLURM_PROCID",
                        "SLURM_LAUNCH_NODE_IPADDR", "SLURM_JOB_ID"})
    unsetenv(v);
  EXPECT_EQ(o.world_size, 4);
  EXPECT_EQ(o.rank, 3);
  EXPECT_EQ(o.master_addr, "10.1.2.3");
  EXPECT_EQ(o.master_port, 20000 + 123456 % 20000);
  DistributedOptions bad = o;
  bad.rank = 4;
  EXPECT_THROW(bad.Check(), Error);
}

TEST(Training, HardPixelsWeighMoreInTheLoss) {
  // The coarse plane is 2 cm off and tilted: residuals vary over the image.
  // With the median residual as the threshold, the larger half weighs 5x
  // and the loss (normalised by the weights) grows; with a threshold above
  // every residual nothing is hard and the loss is the plain one.
  const PairData pair = PlanePair(0.02, 0.1, 128, 96);
  std::vector<float> residuals;
  for (int y = 0; y < pair.gt_residual.rows; ++y)
    for (int x = 0; x < pair.gt_residual.cols; ++x)
      if (pair.gt_weight.at<uint8_t>(y, x))
        residuals.push_back(std::abs(pair.gt_residual.at<float>(y, x)));
  ASSERT_GT(residuals.size(), 1000u);
  std::nth_element(residuals.begin(), residuals.begin() + residuals.size() / 2,
                   residuals.end());
  const double median = residuals[residuals.size() / 2];
  auto first_loss = [&](double weight, double threshold) {
    StereoModel model = StereoModel::Create(TinyConfig(), 6);
    TrainOptions o = QuickTrainOptions();
    o.batch = 8;
    o.hard_weight = weight;
    o.hard_threshold_px = threshold;
    StereoTrainer trainer(&model, o);
    return trainer.Step({&pair}, 3, 0).loss;
  };
  const double plain = first_loss(0, 1);
  EXPECT_DOUBLE_EQ(first_loss(4, 1e6), plain);  // no pixel is hard
  EXPECT_GT(first_loss(4, median), plain * 1.01);
}

TEST(Training, AugmentationIsDeterministicPerSeedAndKeepsTheImage) {
  cv::Mat image(64, 80, CV_8UC3);
  cv::randu(image, 40, 200);
  const cv::Mat a = AugmentImage(image, 7), b = AugmentImage(image, 7);
  const cv::Mat c = AugmentImage(image, 8);
  ASSERT_EQ(a.type(), CV_8UC3);
  ASSERT_EQ(a.size(), image.size());
  EXPECT_EQ(cv::norm(a, b, cv::NORM_INF), 0);
  EXPECT_GT(cv::norm(a, c, cv::NORM_L1), 0);
  // A photometric change, not a new picture: still strongly correlated.
  cv::Mat fa, fi;
  cv::cvtColor(a, fa, cv::COLOR_BGR2GRAY);
  cv::cvtColor(image, fi, cv::COLOR_BGR2GRAY);
  fa.convertTo(fa, CV_64F);
  fi.convertTo(fi, CV_64F);
  cv::Scalar ma, sa, mi, si;
  cv::meanStdDev(fa, ma, sa);
  cv::meanStdDev(fi, mi, si);
  const double corr =
      cv::mean((fa - ma[0]).mul(fi - mi[0]))[0] / (sa[0] * si[0]);
  EXPECT_GT(corr, 0.5);
}

TEST(StereoStage, FusionAveragesAgreementAndFlagsConflict) {
  const cv::Size size(4, 1);
  PairRefinement a, b;
  a.depth = (cv::Mat_<float>(1, 4) << 2.000f, 2.000f, 2.000f, 0.0f);
  b.depth = (cv::Mat_<float>(1, 4) << 2.002f, 2.100f, 0.0f, 0.0f);
  const cv::Mat seen = cv::Mat(size, CV_8U, cv::Scalar(255));
  StereoStageOptions options;
  const FusedDepth f = FuseNeighbours({a, b}, {seen, seen}, options);
  EXPECT_NEAR(f.depth.at<float>(0, 0), 2.001f, 1e-6);  // agree: mean
  EXPECT_NEAR(f.confidence.at<float>(0, 0), std::exp(-0.002 / 0.003), 1e-4);
  EXPECT_NEAR(f.depth.at<float>(0, 1), 2.0f, 1e-6);  // conflict: nearer
  EXPECT_LT(f.confidence.at<float>(0, 1), 0.1f);
  EXPECT_NEAR(f.depth.at<float>(0, 2), 2.0f, 1e-6);  // one estimate
  EXPECT_NEAR(f.confidence.at<float>(0, 2), 0.5f, 1e-6);
  EXPECT_EQ(f.depth.at<float>(0, 3), 0.0f);  // none
  // A neighbour that does not see the point is ignored.
  const cv::Mat unseen = cv::Mat::zeros(size, CV_8U);
  const FusedDepth g = FuseNeighbours({a, b}, {seen, unseen}, options);
  EXPECT_NEAR(g.depth.at<float>(0, 1), 2.0f, 1e-6);
  EXPECT_NEAR(g.confidence.at<float>(0, 1), 0.5f, 1e-6);
  // Only estimates off the coarse flow count: b left pixel 1 at the coarse
  // depth, so a's refinement stands alone; where neither moved, the coarse
  // depth is kept, marked unrefined (confidence 0).
  a.residual_px = (cv::Mat_<float>(1, 4) << 0.5f, 0.3f, 0.0f, 0.0f);
  b.residual_px = (cv::Mat_<float>(1, 4) << 0.4f, 0.0f, 0.0f, 0.0f);
  const FusedDepth h = FuseNeighbours({a, b}, {seen, seen}, options);
  EXPECT_NEAR(h.depth.at<float>(0, 0), 2.001f, 1e-6);
  EXPECT_NEAR(h.depth.at<float>(0, 1), 2.0f, 1e-6);
  EXPECT_NEAR(h.confidence.at<float>(0, 1), 0.5f, 1e-6);
  EXPECT_NEAR(h.depth.at<float>(0, 2), 2.0f, 1e-6);
  EXPECT_EQ(h.confidence.at<float>(0, 2), 0.0f);
}

TEST(StereoMethod, NamesRoundTrip) {
  for (auto m :
       {StereoMethod::kCoarse, StereoMethod::kClassical, StereoMethod::kNoDiff,
        StereoMethod::kDiffusion, StereoMethod::kCostNet})
    EXPECT_EQ(ParseStereoMethod(StereoMethodName(m)), m);
  EXPECT_THROW(ParseStereoMethod("raft"), Error);
}

TEST(PhotoGate, KeepsTrueMatchesAndRejectsWrongOnesAndFlatImages) {
  // Coarse 30 mm in front of the plane: the true residual is over a pixel.
  const PairData pair = PlanePair(0.03, 0.0);
  const cv::Mat weight = pair.gt_weight > 0;
  const double pixels = cv::countNonZero(weight);
  ASSERT_GT(pixels, 5000);
  ASSERT_GT(cv::mean(cv::abs(pair.gt_residual), weight)[0], 1.0);
  auto kept_share = [&](const PairData& p, const cv::Mat& residual) {
    PairRefinement r = FinishRefinement(p, residual);
    const PhotoGateReport report =
        GateByPhotoConsistency(p, PhotoGateOptions(), &r);
    // Rejected pixels are back on the coarse flow; kept ones unchanged.
    const cv::Mat back = (r.residual_px == 0) & weight;
    const cv::Mat same = (cv::abs(r.residual_px - residual) < 1e-6) & weight;
    EXPECT_EQ(cv::countNonZero(back | same), cv::countNonZero(weight));
    return report.moved > 0 ? static_cast<double>(report.kept) / report.moved
                            : 0.0;
  };
  cv::Mat truth = pair.gt_residual.clone();
  truth.setTo(0, ~weight);
  EXPECT_GT(kept_share(pair, truth), 0.9);
  // The wrong way by as much: the coarse flow is better almost everywhere.
  EXPECT_LT(kept_share(pair, -truth), 0.1);
  // Images without texture confirm nothing.
  PairData flat = pair;
  flat.image_m = cv::Mat(pair.image_m.size(), CV_8UC3, cv::Scalar(90, 90, 90));
  flat.image_n = cv::Mat(pair.image_n.size(), CV_8UC3, cv::Scalar(90, 90, 90));
  EXPECT_EQ(kept_share(flat, truth), 0.0);
}

TEST(StereoTrainer, BadTrainOptionsAreRefused) {
  TrainOptions o;
  EXPECT_EQ(ErrorOf([&] { o.Check(); }), "(no error)");
  o.ema_decay = 1.0;
  EXPECT_TRUE(Contains(ErrorOf([&] { o.Check(); }), "EMA decay"));
  o = TrainOptions();
  o.batch = 0;
  EXPECT_TRUE(Contains(ErrorOf([&] { o.Check(); }), "batch"));
  o = TrainOptions();
  o.learning_rate = -1;
  StereoModel model = StereoModel::Create(TinyConfig(), 1);
  EXPECT_TRUE(
      Contains(ErrorOf([&] { StereoTrainer(&model, o); }), "learning rate"));
}

}  // namespace
}  // namespace diffustereo
