#include "diffustereo/geometry/camera.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include "diffustereo/geometry/primitives.h"
#include "diffustereo/util/error.h"

namespace diffustereo {
namespace {

Camera TestCamera(bool distorted) {
  Camera c = LookAtCamera("c", 640, 480, 500, {0.3, 1.2, 2.5}, {0, 1, 0});
  c.K(0, 1) = 0.5;  // a little skew exercises the full K
  if (distorted) c.dist << -0.21, 0.05, 0.001, -0.0007, -0.004;
  return c;
}

class ProjectUnproject : public ::testing::TestWithParam<bool> {};

TEST_P(ProjectUnproject, IsIdentityOverPixelGrid) {
  const Camera camera = TestCamera(GetParam());
  double worst = 0;
  for (int y = 0; y < camera.height; y += 12) {
    for (int x = 0; x < camera.width; x += 12) {
      const Eigen::Vector2d pixel(x + 0.25, y - 0.125);
      for (double depth : {0.5, 2.0, 7.5}) {
        const Eigen::Vector3d p = camera.Unproject(pixel, depth);
        EXPECT_NEAR(camera.CamFromWorld(p).z(), depth, 1e-12);
        worst = std::max(worst, (camera.Project(p) - pixel).norm());
      }
    }
  }
  EXPECT_LT(worst, 1e-9);
}

INSTANTIATE_TEST_SUITE_P(Distortion, ProjectUnproject,
                         ::testing::Values(false, true));

TEST(Camera, RayPassesThroughUnprojectedPoint) {
  const Camera camera = TestCamera(true);
  const Eigen::Vector2d pixel(100.5, 400.25);
  const Eigen::Vector3d p = camera.Unproject(pixel, 3.0);
  const Eigen::Vector3d ray = camera.PixelRay(pixel);
  EXPECT_NEAR(ray.norm(), 1.0, 1e-12);
  const Eigen::Vector3d v = p - camera.Center();
  EXPECT_LT(v.normalized().cross(ray).norm(), 1e-12);
  EXPECT_GT(v.dot(ray), 0);
}

TEST(Camera, ResizingKeepsPixelCentresAndUndoesItself) {
  const Camera camera = TestCamera(false);
  const Camera small = ScaledCamera(camera, 0.25);
  ASSERT_EQ(small.width, 160);
  ASSERT_EQ(small.height, 120);
  // A full-size pixel u lands at (u + 0.5) / 4 - 0.5 in the small image.
  const Eigen::Vector3d X = camera.Unproject({101.0, 57.0}, 2.0);
  const Eigen::Vector2d p = small.Project(X);
  EXPECT_NEAR(p.x(), (101.0 + 0.5) / 4 - 0.5, 1e-9);
  EXPECT_NEAR(p.y(), (57.0 + 0.5) / 4 - 0.5, 1e-9);
  const Camera back = ResizedCamera(small, camera.width, camera.height);
  EXPECT_EQ(back.width, camera.width);
  EXPECT_LT((back.K - camera.K).norm(), 1e-12);
}

TEST(Camera, CentreAndViewDirection) {
  const Camera camera = LookAtCamera("c", 100, 100, 80, {1, 2, 3}, {1, 2, 0});
  EXPECT_LT((camera.Center() - Eigen::Vector3d(1, 2, 3)).norm(), 1e-12);
  EXPECT_LT((camera.ViewDirection() - Eigen::Vector3d(0, 0, -1)).norm(), 1e-12);
  EXPECT_LT((camera.UpDirection() - Eigen::Vector3d(0, 1, 0)).norm(), 1e-12);
  // The principal point projects onto the optical axis.
  EXPECT_LT((camera.Project({1, 2, 0}) - camera.PrincipalPoint()).norm(), 1e-9);
}

TEST(Camera, DistortionMatchesOpenCvModel) {
  Camera camera = TestCamera(true);
  const Eigen::Vector2d u(0.3, -0.2);
  const double k1 = camera.dist[0], k2 = camera.dist[1], p1 = camera.dist[2],
               p2 = camera.dist[3], k3 = camera.dist[4];
  const double r2 = u.squaredNorm();
  const double radial = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2;
  const Eigen::Vector2d expected(
      u.x() * radial + 2 * p1 * u.x() * u.y() + p2 * (r2 + 2 * u.x() * u.x()),
      u.y() * radial + p1 * (r2 + 2 * u.y() * u.y()) + 2 * p2 * u.x() * u.y());
  EXPECT_LT((camera.Distort(u) - expected).norm(), 1e-15);
  EXPECT_LT((camera.Undistort(expected) - u).norm(), 1e-13);
}

TEST(Camera, CheckRejectsBadCameras) {
  Camera good = TestCamera(false);
  EXPECT_NO_THROW(good.Check());

  Camera focal = good;
  focal.K(0, 0) = 0;
  try {
    focal.Check();
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("focal"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("'c'"), std::string::npos);
  }

  Camera scaled = good;
  scaled.R.row(0) *= 1.001;
  EXPECT_THROW(scaled.Check(), Error);
  Camera reflected = good;
  reflected.R.row(0) *= -1;
  EXPECT_THROW(reflected.Check(), Error);
  Camera nan = good;
  nan.t.x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(nan.Check(), Error);
  Camera size = good;
  size.width = 0;
  EXPECT_THROW(size.Check(), Error);
}

}  // namespace
}  // namespace diffustereo
