#include "diffustereo/coarse/rig_refinement.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <random>

#include "diffustereo/eval/rig_metrics.h"
#include "diffustereo/geometry/pair_geometry.h"
#include "diffustereo/geometry/primitives.h"
#include "diffustereo/render/capture_writer.h"
#include "diffustereo/render/ray_caster.h"
#include "diffustereo/synth/synth_capture.h"
#include "diffustereo/synth/test_scene.h"
#include "diffustereo/util/error.h"

namespace diffustereo {
namespace {

// A textured sphere seen by an 8-camera ring (no sensor noise).
TestScene MakeRingScene(int size) {
  return RenderTestScene(TestRing(8, size),
                         MakeIcosphere(6, 0.3, {0, 0.95, 0}));
}

// Each camera turned by `deg` about a random axis and moved by `m`.
Rig Perturb(const Rig& rig, double deg, double m, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal;
  Rig out = rig;
  for (Camera& c : out.cameras) {
    const Eigen::Vector3d axis =
        Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized();
    const Eigen::Vector3d dir =
        Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized();
    const Eigen::Vector3d center = c.Center() + m * dir;
    c.R = Eigen::AngleAxisd(deg * M_PI / 180, axis).toRotationMatrix() * c.R;
    c.t = -c.R * center;
  }
  return out;
}

// What matching depends on: the mean distance (pixels) of true
// correspondences between ring neighbours (points of the sphere projected
// by the true rig) to their epipolar lines under `rig`. Blind to a motion
// of the whole rig, which the images cannot tell.
double EpipolarError(const Rig& rig, const Rig& truth) {
  const TriangleMesh sphere = MakeIcosphere(3, 0.3, {0, 0.95, 0});
  double sum = 0;
  int count = 0;
  const int n = static_cast<int>(rig.cameras.size());
  for (int i = 0; i < n; ++i) {
    const int j = (i + 1) % n;
    const Camera &a = rig.cameras[i], &b = rig.cameras[j];
    const Eigen::Matrix3d F = FundamentalMatrix(a, b);
    for (int v = 0; v < sphere.NumVertices(); ++v) {
      const Eigen::Vector3d X = sphere.vertices.row(v).transpose();
      const Eigen::Vector3d ca = truth.cameras[i].Center() - X;
      const Eigen::Vector3d cb = truth.cameras[j].Center() - X;
      const Eigen::Vector3d normal = (X - Eigen::Vector3d(0, 0.95, 0));
      if (normal.dot(ca) <= 0 || normal.dot(cb) <= 0) continue;  // unseen
      const Eigen::Vector2d pa = truth.cameras[i].Project(X);
      const Eigen::Vector2d pb = truth.cameras[j].Project(X);
      const Eigen::Vector3d l = F * pa.homogeneous();
      sum += std::abs(l.dot(pb.homogeneous())) / l.head<2>().norm();
      ++count;
    }
  }
  return sum / count;
}

TEST(RigRefinement, MiscalibratedRingIsPulledBackTowardsTheTruth) {
  const TestScene scene = MakeRingScene(384);
  const Rig noisy = Perturb(scene.rig, 0.15, 0.002, 3);
  RigRefinementOptions options;
  RigRefinementReport report;
  const Rig refined =
      RefineRig(noisy, scene.images, scene.masks, options, &report);
  ASSERT_TRUE(report.refined)
      << report.pairs << " pairs, " << report.observations << " obs, rms "
      << report.rms_before_px;
  EXPECT_GE(report.pairs, 8);
  EXPECT_GT(report.observations, 1000);
  EXPECT_GT(report.inliers, 0.6 * report.observations);
  EXPECT_LT(report.rms_after_px, 1.6);  // SIFT on a smooth noise texture
  const double before = EpipolarError(noisy, scene.rig);
  const double after = EpipolarError(refined, scene.rig);
  EXPECT_GT(before, 1.0);
  EXPECT_LT(after, 0.35 * before) << before << " -> " << after;
}

TEST(RigRefinement, AnExactRigIsKeptOrBarelyMoved) {
  const TestScene scene = MakeRingScene(384);
  RigRefinementOptions options;
  RigRefinementReport report;
  const Rig refined =
      RefineRig(scene.rig, scene.images, scene.masks, options, &report);
  EXPECT_LT(EpipolarError(refined, scene.rig), 0.3);
  EXPECT_LT(report.max_rotation_deg, 0.2);
  EXPECT_LT(report.max_center_m, 0.006);
}

// Dense correspondences: the true depth (what matching finds, to a few mm)
// given with the miscalibrated rig, carried into the neighbours and aligned.
TEST(RigRefinement, DenseCorrespondencesRecoverTheRigToAFractionOfAPixel) {
  const TestScene scene = MakeRingScene(384);
  const Rig noisy = Perturb(scene.rig, 0.15, 0.002, 3);
  RigRefinementReport report;
  const Rig refined = RefineRigFromDepths(noisy, scene.images, scene.masks,
                                          scene.depth_m, {}, &report);
  ASSERT_TRUE(report.refined) << report.pairs << " pairs";
  EXPECT_EQ(report.pairs, 32);            // 8 views x 2 neighbours x 2 sides
  EXPECT_GT(report.observations, 20000);  // measured 35,439
  EXPECT_LT(report.rms_after_px, 0.2);    // measured 0.096 (2.09 before)
  const double before = EpipolarError(noisy, scene.rig);
  const double after = EpipolarError(refined, scene.rig);
  EXPECT_GT(before, 1.0);
  // Measured 1.30 -> 0.026 px (SIFT on the same scene: 0.4).
  EXPECT_LT(after, 0.06) << before << " -> " << after;
  // Small errors everywhere: no camera stands out.
  EXPECT_TRUE(report.suspect_cameras.empty()) << report.suspect_cameras.front();

  // An affine warp per patch instead leaves the sphere's curvature within
  // each patch in the tracks: measured 0.20 px RMS, 0.043 px epipolar.
  RigRefinementOptions affine;
  affine.relief_warp = false;
  RigRefinementReport affine_report;
  const Rig affine_rig = RefineRigFromDepths(
      noisy, scene.images, scene.masks, scene.depth_m, affine, &affine_report);
  EXPECT_GT(affine_report.rms_after_px, 1.5 * report.rms_after_px);
  EXPECT_GT(EpipolarError(affine_rig, scene.rig), 1.3 * after);
}

// One camera aimed 2 degrees off (18 px at 256 px, beyond the alignment's
// reach) among cameras off by 0.15: it is named, not absorbed.
TEST(RigRefinement, AWildlyWrongCameraIsNamed) {
  const TestScene scene = MakeRingScene(256);
  Rig noisy = Perturb(scene.rig, 0.15, 0.002, 3);
  Camera& wrong = noisy.cameras[3];
  const Eigen::Vector3d center = wrong.Center();
  wrong.R = Eigen::AngleAxisd(2 * M_PI / 180, Eigen::Vector3d::UnitY())
                .toRotationMatrix() *
            wrong.R;
  wrong.t = -wrong.R * center;
  RigRefinementReport report;
  RefineRigFromDepths(noisy, scene.images, scene.masks, scene.depth_m, {},
                      &report);
  ASSERT_EQ(report.camera_observations.size(), 8u);
  EXPECT_EQ(report.suspect_cameras, std::vector<std::string>{"cam03"})
      << "cam03 observations " << report.camera_observations[3] << ", cam02 "
      << report.camera_observations[2];
}

// Focal lengths off by 1 % (and the poses by 0.05 degrees, 1 mm): two
// rounds of refining them with the poses, as the coarse stage runs them,
// bring them back to a small fraction of that; without refine_intrinsics
// they stay as given.
TEST(RigRefinement, FocalLengthsOffByOnePercentAreRecovered) {
  const TestScene scene = MakeRingScene(384);
  const Rig noisy = PerturbFocal(Perturb(scene.rig, 0.05, 0.001, 5), 1, 7);
  RigRefinementOptions options;
  options.refine_intrinsics = true;
  RigRefinementReport report;
  Rig refined = RefineRigFromDepths(noisy, scene.images, scene.masks,
                                    scene.depth_m, options, &report);
  ASSERT_TRUE(report.refined);
  options.dense_keep_below_px = 0;  // later rounds always refine
  refined = RefineRigFromDepths(refined, scene.images, scene.masks,
                                scene.depth_m, options, &report);
  ASSERT_TRUE(report.refined);
  const RigMetrics before = EvaluateRig(noisy, scene.rig);
  const RigMetrics after = EvaluateRig(refined, scene.rig);
  EXPECT_NEAR(before.mean_focal_percent, 1, 1e-9);
  // Measured 0.047 % mean, 0.095 % worst.
  EXPECT_LT(after.mean_focal_percent, 0.08);
  EXPECT_LT(after.max_focal_percent, 0.15);
  EXPECT_LT(EpipolarError(refined, scene.rig), 0.2);
  // A shifted principal point and a turn move the image alike; the prior
  // keeps the one from standing in for the other. Measured 0.12 px mean,
  // 0.20 worst, 0.020 degrees; with a 5 px prior 0.68 / 1.08 px and 0.041
  // degrees, for the same epipolar error.
  EXPECT_LT(after.mean_principal_px, 0.25);
  EXPECT_LT(after.max_principal_px, 0.4);
  EXPECT_LT(after.mean_rotation_deg, 0.03);

  options.refine_intrinsics = false;
  options.dense_step_px = 12;  // a quarter of the alignments: enough here
  const Rig poses_only = RefineRigFromDepths(noisy, scene.images, scene.masks,
                                             scene.depth_m, options, &report);
  ASSERT_TRUE(report.refined);
  EXPECT_NEAR(EvaluateRig(poses_only, scene.rig).mean_focal_percent, 1, 1e-9);
  EXPECT_EQ(report.max_focal_change, 0);
}

// The exact rig is kept after the sparse check, at a fraction of the
// alignments of the full tracks, and the full tracks would keep it too.
TEST(RigRefinement, AnExactRigIsKeptAfterTheSparseCheck) {
  const TestScene scene = MakeRingScene(256);
  RigRefinementReport sparse, full;
  const Rig kept = RefineRigFromDepths(scene.rig, scene.images, scene.masks,
                                       scene.depth_m, {}, &sparse);
  RigRefinementOptions no_check;
  no_check.dense_check_sparser = 1;
  RefineRigFromDepths(scene.rig, scene.images, scene.masks, scene.depth_m,
                      no_check, &full);
  EXPECT_FALSE(sparse.refined);
  EXPECT_FALSE(full.refined);
  for (size_t i = 0; i < kept.cameras.size(); ++i)
    EXPECT_EQ((kept.cameras[i].R - scene.rig.cameras[i].R).norm(), 0);
  // About 1/16 of the observations (step 24 px instead of 6): measured 846
  // of 13,563.
  EXPECT_GT(sparse.observations, 500);
  EXPECT_LT(sparse.observations, full.observations / 10)
      << sparse.observations << " vs " << full.observations;
  // The same residual from either sample: measured 0.26 and 0.32 px (the
  // gate is at 1.2).
  EXPECT_NEAR(sparse.rms_before_px, full.rms_before_px, 0.15)
      << sparse.rms_before_px << " vs " << full.rms_before_px;
  EXPECT_TRUE(sparse.suspect_cameras.empty());
}

TEST(RigRefinement, NothingToMatchKeepsTheRig) {
  TestScene scene = MakeRingScene(128);
  for (cv::Mat& image : scene.images) image.setTo(cv::Scalar(90, 90, 90));
  RigRefinementReport report;
  const Rig out = RefineRig(scene.rig, scene.images, scene.masks, {}, &report);
  EXPECT_FALSE(report.refined);
  for (size_t i = 0; i < out.cameras.size(); ++i)
    EXPECT_EQ((out.cameras[i].R - scene.rig.cameras[i].R).norm(), 0);
  RigRefinementOptions bad;
  bad.ratio = 0;
  EXPECT_THROW(RefineRig(scene.rig, scene.images, scene.masks, bad), Error);
  // Plain images: no dense correspondence survives the alignment.
  const Rig dense = RefineRigFromDepths(scene.rig, scene.images, scene.masks,
                                        scene.depth_m, {}, &report);
  EXPECT_FALSE(report.refined);
  EXPECT_EQ((dense.cameras[0].R - scene.rig.cameras[0].R).norm(), 0);
}

}  // namespace
// A camera moved 6 mm along its axis with its focal length shortened to
// match (a dolly zoom) looks nearly the same: the images cannot undo it. A
// prior around the rig a round starts from keeps it; one around the
// calibration brings the camera back (what later rounds of --refine-
// intrinsics rely on).
TEST(RigRefinement, ThePriorHoldsTheCamerasNearTheirCalibration) {
  const TestScene scene = MakeRingScene(384);
  Rig start = scene.rig;
  Camera& c = start.cameras[2];
  const Eigen::Vector3d center = c.Center();
  const Eigen::Vector3d axis = c.R.row(2).transpose();
  const double step_m = 0.006, zoom = 1 - step_m / center.norm();
  c.t = -c.R * (center + step_m * axis);
  c.K(0, 0) *= zoom;
  c.K(1, 1) *= zoom;
  // Measured 0.011 px: nothing for the tracks to see.
  EXPECT_LT(EpipolarError(start, scene.rig), 0.03);
  const CameraPoseError moved = EvaluateRig(start, scene.rig).cameras[2];
  EXPECT_GT(moved.center_mm, 4);  // 4.50 after the similarity alignment

  RigRefinementOptions options;
  options.refine_intrinsics = true;
  options.dense_keep_below_px = 0;
  RigRefinementReport report;
  const Rig from_start = RefineRigFromDepths(start, scene.images, scene.masks,
                                             scene.depth_m, options, &report);
  const Rig from_calibration =
      RefineRigFromDepths(start, scene.images, scene.masks, scene.depth_m,
                          options, &report, &scene.rig);
  const CameraPoseError kept = EvaluateRig(from_start, scene.rig).cameras[2];
  const CameraPoseError back =
      EvaluateRig(from_calibration, scene.rig).cameras[2];
  // Measured 4.37 mm / 0.26 % against 0.19 mm / 0.024 % (0.27 % given).
  EXPECT_GT(kept.center_mm, 0.8 * moved.center_mm);
  EXPECT_GT(kept.focal_percent, 0.2);
  EXPECT_LT(back.center_mm, 0.5);
  EXPECT_LT(back.focal_percent, 0.05);
}

}  // namespace diffustereo
