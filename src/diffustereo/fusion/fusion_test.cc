#include "diffustereo/fusion/fusion.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <iostream>

#include "diffustereo/eval/mesh_metrics.h"
#include "diffustereo/geometry/primitives.h"
#include "diffustereo/render/ray_caster.h"
#include "diffustereo/util/error.h"

namespace diffustereo {
namespace {

struct SphereViews {
  std::vector<Camera> cameras;
  std::vector<cv::Mat> depths;
};

SphereViews Render(const Eigen::Vector3d& center, double radius,
                   int resolution) {
  RayCaster caster;
  caster.AddSphere(center, radius);
  caster.Commit();
  RingRigOptions ring;
  ring.num_cameras = 8;
  ring.width = ring.height = resolution;
  ring.target = center;
  ring.height_m = center.y() + 0.6;
  ring.radius_m = 2.0;
  ring.fov_deg = 30;
  SphereViews v;
  v.cameras = MakeRingRig(ring).cameras;
  RenderOptions render;
  render.normals = render.ids = false;
  for (const Camera& c : v.cameras)
    v.depths.push_back(caster.Render(c, render).depth_m);
  return v;
}

TEST(Fusion, ExactSphereDepthsGiveSubMillimetreMesh) {
  const Eigen::Vector3d center(0, 1, 0);
  const SphereViews views = Render(center, 0.3, 256);
  // The ring sees little of the underside: the coarse mesh (here exact)
  // fills it.
  const TriangleMesh coarse = MakeIcosphere(5, 0.3, center);
  FuseOptions options;
  options.poisson_depth = 8;
  options.poisson_depth = 7;
  const TriangleMesh fused =
      FuseViews(views.cameras, views.depths, {}, {}, coarse, options,
                [](const std::string& s) { std::cerr << s << "\n"; });
  MeshEvalOptions eval;
  eval.samples = 50000;
  const MeshMetrics m =
      EvaluateMesh(fused, MakeIcosphere(6, 0.3, center), eval);
  EXPECT_LT(m.chamfer_mm, 0.5) << "P2S " << m.p2s_mm << " S2P " << m.s2p_mm;
}

// One camera's calibration off by 2 mm / 0.1°: its points sit beside the
// others'; non-rigid ICP moves them back.
TEST(Fusion, IcpRealignsAMiscalibratedView) {
  const Eigen::Vector3d center(0, 1, 0);
  const SphereViews views = Render(center, 0.3, 256);
  std::vector<Camera> cameras = views.cameras;
  Camera& off = cameras[0];
  const Eigen::Vector3d shift_m(0.002, 0, 0);
  off.t += off.R * shift_m;  // centre moves by -shift in world
  off.R = Eigen::AngleAxisd(0.1 * M_PI / 180, Eigen::Vector3d::UnitY())
              .toRotationMatrix() *
          off.R;
  const TriangleMesh coarse = MakeIcosphere(5, 0.3, center);
  const TriangleMesh truth = MakeIcosphere(6, 0.3, center);
  MeshEvalOptions eval;
  eval.samples = 50000;
  FuseOptions options;
  options.poisson_depth = 7;
  FuseReport with_report, without_report;
  const MeshMetrics with =
      EvaluateMesh(FuseViews(cameras, views.depths, {}, {}, coarse, options, {},
                             &with_report),
                   truth, eval);
  options.icp = false;
  const MeshMetrics without =
      EvaluateMesh(FuseViews(cameras, views.depths, {}, {}, coarse, options, {},
                             &without_report),
                   truth, eval);
  EXPECT_LT(with.chamfer_mm, without.chamfer_mm);
  EXPECT_LT(with_report.icp.rms_after_m, 0.5 * with_report.icp.rms_before_m)
      << "RMS " << with_report.icp.rms_before_m << " -> "
      << with_report.icp.rms_after_m;
  // The miscalibrated view moved most.
  const std::vector<double>& moved = with_report.icp.mean_displacement_m;
  ASSERT_EQ(moved.size(), 8u);
  for (size_t v = 1; v < moved.size(); ++v) EXPECT_GT(moved[0], moved[v]);
  std::cerr << "Chamfer " << without.chamfer_mm << " -> " << with.chamfer_mm
            << " mm, RMS " << 1e3 * with_report.icp.rms_before_m << " -> "
            << 1e3 * with_report.icp.rms_after_m << " mm\n";
}

TEST(Fusion, DepthPointsHaveOutwardNormals) {
  const Eigen::Vector3d center(0, 1, 0);
  const SphereViews views = Render(center, 0.3, 128);
  const OrientedPoints p =
      DepthToPoints(views.cameras[0], views.depths[0], cv::Mat(), cv::Mat(),
                    DepthPointsOptions{});
  ASSERT_GT(p.Size(), 1000);
  for (int i = 0; i < p.Size(); i += 13) {
    const Eigen::Vector3d out =
        (p.points.row(i).transpose() - center).normalized();
    EXPECT_GT(p.normals.row(i).dot(out), 0.95);
    EXPECT_NEAR((p.points.row(i).transpose() - center).norm(), 0.3, 1e-5);
  }
}

// Views without a depth map are left out; the others and the coarse mesh
// still give the sphere.
TEST(Fusion, MissingViewsAreSkipped) {
  const Eigen::Vector3d center(0, 1, 0);
  SphereViews views = Render(center, 0.3, 128);
  views.depths[1] = cv::Mat();
  views.depths[5] = cv::Mat();
  FuseOptions options;
  options.poisson_depth = 6;
  FuseReport report;
  const TriangleMesh fused =
      FuseViews(views.cameras, views.depths, {}, {},
                MakeIcosphere(4, 0.3, center), options, {}, &report);
  EXPECT_EQ(report.icp.mean_displacement_m.size(), 6u);
  MeshEvalOptions eval;
  eval.samples = 20000;
  EXPECT_LT(EvaluateMesh(fused, MakeIcosphere(6, 0.3, center), eval).chamfer_mm,
            2.0);
}

TEST(Fusion, NothingRefinedGivesTheCoarseMeshItself) {
  // Confidence 0 everywhere (the stereo stage's "not refined"): no view
  // point, so re-meshing could only lose detail; the coarse mesh comes back.
  const Eigen::Vector3d center(0, 1, 0);
  const SphereViews views = Render(center, 0.3, 64);
  std::vector<cv::Mat> confidences, images;
  for (const cv::Mat& d : views.depths) {
    confidences.push_back(cv::Mat::zeros(d.size(), CV_32F));
    images.push_back(cv::Mat(d.size(), CV_8UC3, cv::Scalar(20, 120, 220)));
  }
  const TriangleMesh coarse = MakeIcosphere(3, 0.3, center);
  FuseReport report;
  const TriangleMesh fused =
      FuseViews(views.cameras, views.depths, confidences, images, coarse,
                FuseOptions{}, {}, &report);
  EXPECT_EQ(report.view_points, 0);
  ASSERT_EQ(fused.NumFaces(), coarse.NumFaces());
  EXPECT_EQ((fused.vertices - coarse.vertices).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_EQ(fused.faces, coarse.faces);
  // Coloured from the views (RGB of BGR 20, 120, 220).
  ASSERT_EQ(fused.vertex_colors.rows(), fused.NumVertices());
  EXPECT_NEAR(fused.vertex_colors(0, 0), 220 / 255.0, 1e-6);
}

TEST(Fusion, EmptyDepthsAreRefused) {
  const SphereViews views = Render({0, 1, 0}, 0.3, 64);
  std::vector<cv::Mat> empty;
  for (const cv::Mat& d : views.depths)
    empty.push_back(cv::Mat::zeros(d.size(), CV_32F));
  EXPECT_THROW(
      FuseViews(views.cameras, empty, {}, {}, TriangleMesh{}, FuseOptions{}),
      Error);
}

}  // namespace
}  // namespace diffustereo
