#include "diffustereo/geometry/pair_geometry.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <Eigen/Geometry>

#include "diffustereo/geometry/primitives.h"

namespace diffustereo {
namespace {

struct Pair {
  Camera m, n;
};

// Two cameras 30 degrees apart on a 2.5 m ring, 320 x 240.
Pair TestPair() {
  RingRigOptions options;
  options.num_cameras = 12;
  options.width = 320;
  options.height = 240;
  const Rig rig = MakeRingRig(options);
  return {rig.cameras[0], rig.cameras[1]};
}

// Depth map of the plane {X : normal . X = offset} (world) seen by `camera`.
cv::Mat PlaneDepth(const Camera& camera, const Eigen::Vector3d& normal,
                   double offset) {
  cv::Mat depth(camera.height, camera.width, CV_32F);
  const Eigen::Vector3d c = camera.Center();
  for (int y = 0; y < camera.height; ++y)
    for (int x = 0; x < camera.width; ++x) {
      const Eigen::Vector3d d = camera.PixelRay({x, y});
      const double t = (offset - normal.dot(c)) / normal.dot(d);
      depth.at<float>(y, x) =
          static_cast<float>(t * d.dot(camera.ViewDirection()));
    }
  return depth;
}

TEST(PairGeometry, PlaneFlowIsTheHomography) {
  const Pair p = TestPair();
  const Eigen::Vector3d normal = Eigen::Vector3d(0.2, 0.1, 1).normalized();
  const double offset = normal.dot(Eigen::Vector3d(0, 0.95, 0.1));
  const cv::Mat depth = PlaneDepth(p.m, normal, offset);
  const PairMaps maps = ComputePairMaps(p.m, p.n, depth);
  // Plane in m's camera frame: n_m . X = d_m; H = Kn (R + t n_m^T / d_m) Km^-1.
  const Eigen::Matrix3d R = p.n.R * p.m.R.transpose();
  const Eigen::Vector3d t = p.n.t - R * p.m.t;
  const Eigen::Vector3d n_m = p.m.R * normal;
  const double d_m = offset + n_m.dot(p.m.t);  // n.X_w = offset, X_w = R^T(X-t)
  const Eigen::Matrix3d H =
      p.n.K * (R + t * n_m.transpose() / d_m) * p.m.K.inverse();
  double worst = 0;
  for (int y = 0; y < depth.rows; ++y)
    for (int x = 0; x < depth.cols; ++x) {
      ASSERT_EQ(maps.valid.at<uint8_t>(y, x), 255);
      const Eigen::Vector3d h = H * Eigen::Vector3d(x, y, 1);
      const Eigen::Vector2d expected =
          h.head<2>() / h.z() - Eigen::Vector2d(x, y);
      const cv::Vec2f f = maps.flow.at<cv::Vec2f>(y, x);
      worst = std::max(worst, (Eigen::Vector2d(f[0], f[1]) - expected).norm());
    }
  EXPECT_LT(worst, 1e-3);
}

TEST(PairGeometry, FlowDepthFlowRoundTrip) {
  const Pair p = TestPair();
  const cv::Mat depth =
      PlaneDepth(p.m, Eigen::Vector3d(0.3, -0.2, 1).normalized(), 0.3);
  const PairMaps maps = ComputePairMaps(p.m, p.n, depth);
  const cv::Mat back = DepthFromFlow(p.m, p.n, maps.flow, maps.valid);
  const PairMaps again = ComputePairMaps(p.m, p.n, back);
  EXPECT_LT(cv::norm(again.flow, maps.flow, cv::NORM_INF), 1e-4);
  EXPECT_LT(cv::norm(back, depth, cv::NORM_INF), 1e-5);
  // In double, per point.
  for (double z : {1.7, 2.5, 3.3}) {
    const Eigen::Vector2d o(101.25, 57.5);
    const Eigen::Vector2d q = o + FlowAt(p.m, p.n, o, z);
    EXPECT_NEAR(DepthFromCorrespondence(p.m, p.n, o, q), z, 1e-9);
  }
}

TEST(PairGeometry, EpipolarDirectionIsUnitAndOnTheEpipolarLine) {
  const Pair p = TestPair();
  const Eigen::Matrix3d F = FundamentalMatrix(p.m, p.n);
  double worst_point = 0, worst_direction = 0;
  for (int y = 0; y < p.m.height; y += 17)
    for (int x = 0; x < p.m.width; x += 13) {
      const Eigen::Vector2d o(x, y);
      for (double z : {1.5, 2.5, 3.5}) {
        const Eigen::Vector2d q = o + FlowAt(p.m, p.n, o, z);
        const Eigen::Vector2d e = EpipolarDirectionAt(p.m, p.n, o, z, 0.01);
        EXPECT_NEAR(e.norm(), 1.0, 1e-12);
        const Eigen::Vector3d line = F * Eigen::Vector3d(x, y, 1);
        const double scale = line.head<2>().norm();
        worst_point =
            std::max(worst_point, std::abs(line.dot(q.homogeneous())) / scale);
        worst_direction =
            std::max(worst_direction, std::abs(line.head<2>().dot(e)) / scale);
      }
    }
  EXPECT_LT(worst_point, 1e-6);
  EXPECT_LT(worst_direction, 1e-6);
  // The maps agree with the point functions (float storage).
  const cv::Mat depth(p.m.height, p.m.width, CV_32F, cv::Scalar(2.5));
  const PairMaps maps = ComputePairMaps(p.m, p.n, depth, 0.01);
  const cv::Vec2f e = maps.epipolar.at<cv::Vec2f>(100, 200);
  const Eigen::Vector2d expected =
      EpipolarDirectionAt(p.m, p.n, {200, 100}, 2.5, 0.01);
  EXPECT_LT((Eigen::Vector2d(e[0], e[1]) - expected).norm(), 1e-5);
}

TEST(PairGeometry, VisibilityFindsOcclusion) {
  const Pair p = TestPair();
  // Both see a plane: everything visible. Then n sees a nearer plane: m's
  // points are hidden from n.
  const Eigen::Vector3d normal = Eigen::Vector3d(0, 0, 1);
  const cv::Mat dm = PlaneDepth(p.m, normal, 0.0);
  const cv::Mat dn = PlaneDepth(p.n, normal, 0.0);
  const cv::Mat visible = VisibilityMask(p.m, dm, p.n, dn, 0.005);
  // Pixels of m whose point projects inside n are all visible.
  int inside = 0, seen = 0;
  for (int y = 0; y < dm.rows; ++y)
    for (int x = 0; x < dm.cols; ++x) {
      const Eigen::Vector2d q =
          p.n.Project(p.m.Unproject({x, y}, dm.at<float>(y, x)));
      if (q.x() < 1 || q.y() < 1 || q.x() > p.n.width - 2 ||
          q.y() > p.n.height - 2)
        continue;
      ++inside;
      seen += visible.at<uint8_t>(y, x) > 0;
    }
  EXPECT_GT(inside, 1000);
  EXPECT_EQ(seen, inside);
  const cv::Mat nearer = PlaneDepth(p.n, normal, 0.3);
  EXPECT_EQ(cv::countNonZero(VisibilityMask(p.m, dm, p.n, nearer, 0.005)), 0);
}

}  // namespace
}  // namespace diffustereo
