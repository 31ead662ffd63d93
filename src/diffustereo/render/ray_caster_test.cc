#include "diffustereo/render/ray_caster.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <random>

#include "diffustereo/geometry/primitives.h"
#include "diffustereo/util/error.h"

namespace diffustereo {
namespace {

// 8 cameras on a 3 m ring around the origin, 1024^2.
Rig TestRig(int resolution = 1024) {
  RingRigOptions options;
  options.num_cameras = 8;
  options.radius_m = 3.0;
  options.height_m = 0.4;
  options.target = Eigen::Vector3d::Zero();
  options.width = options.height = resolution;
  options.fov_deg = 45;
  return MakeRingRig(options);
}

Eigen::Vector3d PixelDirection(const Camera& camera, int x, int y) {
  return camera.PixelRay(Eigen::Vector2d(x, y));
}

TEST(RayCaster, UnitSphereDepthAndMaskAreAnalytic) {
  RayCaster caster;
  caster.AddSphere(Eigen::Vector3d::Zero(), 1.0);
  caster.Commit();
  for (const Camera& camera : TestRig().cameras) {
    const RenderedView view = caster.Render(camera);
    const Eigen::Vector3d c = camera.Center();
    int hits = 0, mask_errors = 0;
    double worst = 0;
    for (int y = 0; y < camera.height; ++y) {
      for (int x = 0; x < camera.width; ++x) {
        const Eigen::Vector3d d = PixelDirection(camera, x, y);
        const double b = c.dot(d);
        const double disc = b * b - (c.squaredNorm() - 1.0);
        const bool expected_hit = disc >= 0 && -b - std::sqrt(disc) > 0;
        const bool got_hit = view.mask.at<uint8_t>(y, x) == 255;
        EXPECT_EQ(got_hit, view.depth_m.at<float>(y, x) > 0);
        if (expected_hit != got_hit) ++mask_errors;
        if (!expected_hit || !got_hit) continue;
        ++hits;
        const double t = -b - std::sqrt(disc);
        const double z = t * d.dot(camera.ViewDirection());
        worst = std::max(worst, std::abs(view.depth_m.at<float>(y, x) - z));
        const cv::Vec3f n = view.normal_in_world.at<cv::Vec3f>(y, x);
        const Eigen::Vector3d p = c + t * d;
        ASSERT_LT((Eigen::Vector3d(n[0], n[1], n[2]) - p).norm(), 1e-5);
      }
    }
    EXPECT_EQ(mask_errors, 0) << camera.name;
    EXPECT_GT(hits, 100000) << camera.name;
    EXPECT_LT(worst, 1e-5) << camera.name;
  }
}

TEST(RayCaster, TiltedPlaneDepthMaskAndBarycentricsAreAnalytic) {
  const Eigen::Vector3d u = Eigen::Vector3d(1, 0.3, 0.2).normalized();
  const Eigen::Vector3d v = u.cross(Eigen::Vector3d(0.2, 0.1, 1)).normalized();
  const Eigen::Vector3d center(0.05, -0.02, 0.1);
  const double half_u = 0.8, half_v = 0.6;
  const TriangleMesh plane = MakeRectangle(center, u, v, half_u, half_v);
  const Eigen::Vector3d normal = u.cross(v);
  const RayCaster caster(plane);
  int total_hits = 0;
  for (const Camera& camera : TestRig().cameras) {
    const RenderedView view = caster.Render(camera);
    const Eigen::Vector3d c = camera.Center();
    int mask_errors = 0;
    double worst = 0, worst_bary = 0;
    for (int y = 0; y < camera.height; ++y) {
      for (int x = 0; x < camera.width; ++x) {
        const Eigen::Vector3d d = PixelDirection(camera, x, y);
        const double denom = d.dot(normal);
        bool expected_hit = false;
        double t = 0;
        if (std::abs(denom) > 1e-12) {
          t = (center - c).dot(normal) / denom;
          const Eigen::Vector3d q = c + t * d - center;
          expected_hit = t > 0 && std::abs(q.dot(u)) < half_u &&
                         std::abs(q.dot(v)) < half_v;
        }
        const bool got_hit = view.mask.at<uint8_t>(y, x) == 255;
        if (expected_hit != got_hit) ++mask_errors;
        if (!expected_hit || !got_hit) continue;
        ++total_hits;
        const double z = t * d.dot(camera.ViewDirection());
        worst = std::max(worst, std::abs(view.depth_m.at<float>(y, x) - z));
        // The hit point rebuilt from triangle id + barycentrics.
        const int f = view.triangle_id.at<int>(y, x);
        ASSERT_GE(f, 0);
        const cv::Vec2f bary = view.barycentric.at<cv::Vec2f>(y, x);
        const Eigen::Vector3d p =
            (1 - bary[0] - bary[1]) * plane.vertices.row(plane.faces(f, 0)) +
            bary[0] * plane.vertices.row(plane.faces(f, 1)) +
            bary[1] * plane.vertices.row(plane.faces(f, 2));
        worst_bary = std::max(worst_bary, (p - (c + t * d)).norm());
      }
    }
    EXPECT_EQ(mask_errors, 0) << camera.name;
    EXPECT_LT(worst, 1e-5) << camera.name;
    EXPECT_LT(worst_bary, 1e-5) << camera.name;
  }
  EXPECT_GT(total_hits, 1000000);
}

TEST(RayCaster, SingleRayHitsNearestSurface) {
  RayCaster caster;
  const int near_id =
      caster.AddMesh(MakeRectangle({0, 0, 1}, {1, 0, 0}, {0, 1, 0}, 1, 1));
  const int far_id = caster.AddSphere({0, 0, 3}, 0.5);
  caster.Commit();
  const RayHit hit = caster.Cast({0.1, 0.2, 0}, {0, 0, 1});
  ASSERT_TRUE(hit.hit);
  EXPECT_EQ(hit.geometry_id, near_id);
  EXPECT_NEAR(hit.distance_m, 1.0, 1e-12);
  EXPECT_LT((hit.normal_in_world - Eigen::Vector3d(0, 0, -1)).norm(), 1e-12);
  const RayHit sphere_hit = caster.Cast({1.5, 0, 3}, {-1, 0, 0});
  ASSERT_TRUE(sphere_hit.hit);
  EXPECT_EQ(sphere_hit.geometry_id, far_id);
  EXPECT_NEAR(sphere_hit.distance_m, 1.0, 1e-12);
  EXPECT_FALSE(caster.Cast({5, 5, 0}, {0, 0, 1}).hit);
  EXPECT_FALSE(caster.Cast({0, 0, 0}, {0, 0, 1}, 0.5).hit);
}

TEST(RayCaster, ClosestPointDistances) {
  const Eigen::Vector3d center(0.2, 1.0, -0.3);
  const TriangleMesh plane =
      MakeRectangle(center, {1, 0, 0}, {0, 0, -1}, 0.5, 0.5);  // y = 1.0
  const RayCaster caster(plane);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  MatrixX3dR points(500, 3);
  for (int i = 0; i < points.rows(); ++i)
    points.row(i) << center.x() + uni(rng), center.y() + uni(rng),
        center.z() + uni(rng);
  const std::vector<double> distances = caster.Distances(points);
  for (int i = 0; i < points.rows(); ++i) {
    const Eigen::Vector3d q = points.row(i).transpose() - center;
    // Distance to the square [-0.5, 0.5]^2 in the plane y = 1.
    const double dx = std::max(0.0, std::abs(q.x()) - 0.5);
    const double dz = std::max(0.0, std::abs(q.z()) - 0.5);
    const double expected = std::sqrt(dx * dx + q.y() * q.y() + dz * dz);
    EXPECT_NEAR(distances[i], expected, 1e-9);
  }

  RayCaster sphere_caster;
  sphere_caster.AddSphere({0, 0, 0}, 1.0);
  sphere_caster.Commit();
  const auto closest = sphere_caster.Closest({0, 3, 0});
  EXPECT_NEAR(closest.distance_m, 2.0, 1e-12);
  EXPECT_LT((closest.point_in_world - Eigen::Vector3d(0, 1, 0)).norm(), 1e-12);
}

TEST(RayCaster, ClosestPointOnDegenerateTriangleIsFinite) {
  TriangleMesh mesh = MakeRectangle({0, 0, 0}, {1, 0, 0}, {0, 1, 0}, 1, 1);
  // Add a zero-area triangle (collinear vertices) far from the square.
  mesh.vertices.conservativeResize(10, 3);
  mesh.vertices.row(4) << 5, 0, 0;
  mesh.vertices.row(5) << 6, 0, 0;
  mesh.vertices.row(6) << 7, 0, 0;
  // And one with two coincident vertices (0/0 in the region test).
  mesh.vertices.row(7) << 0, 5, 0;
  mesh.vertices.row(8) << 0, 5, 0;
  mesh.vertices.row(9) << 0, 6, 0;
  mesh.faces.conservativeResize(4, 3);
  mesh.faces.row(2) << 4, 5, 6;
  mesh.faces.row(3) << 7, 8, 9;
  mesh.face_uvs.resize(0, 3);
  const RayCaster caster(mesh);
  const auto c = caster.Closest({6, 0.5, 0});
  EXPECT_NEAR(c.distance_m, 0.5, 1e-12);
  for (const Eigen::Vector3d& p :
       {Eigen::Vector3d(0.3, 5.5, 0.2), Eigen::Vector3d(0, 4.8, 0.1),
        Eigen::Vector3d(-0.2, 6.5, 0)}) {
    const double d = caster.Closest(p).distance_m;
    EXPECT_TRUE(std::isfinite(d));
    const double y = std::clamp(p.y(), 5.0, 6.0);
    EXPECT_NEAR(d, std::hypot(std::hypot(p.x(), p.z()), p.y() - y), 1e-12);
  }
}

TEST(RayCaster, DistortedCameraAgreesWithUndistortedGeometry) {
  Camera camera = TestRig(256).cameras[0];
  camera.dist << -0.15, 0.02, 0.0, 0.0, 0.0;
  RayCaster caster;
  caster.AddSphere(Eigen::Vector3d::Zero(), 1.0);
  caster.Commit();
  const RenderedView view = caster.Render(camera);
  // Every hit pixel unprojects (with distortion) onto the unit sphere.
  double worst = 0;
  for (int y = 0; y < camera.height; ++y)
    for (int x = 0; x < camera.width; ++x) {
      const float z = view.depth_m.at<float>(y, x);
      if (z <= 0) continue;
      worst =
          std::max(worst, std::abs(camera.Unproject({x, y}, z).norm() - 1.0));
    }
  EXPECT_LT(worst, 1e-5);
}

TEST(RayCaster, RejectsEmptyMesh) {
  TriangleMesh empty;
  EXPECT_THROW(RayCaster{empty}, Error);
  RayCaster caster;
  EXPECT_THROW(caster.Commit(), Error);
}

}  // namespace
}  // namespace diffustereo
