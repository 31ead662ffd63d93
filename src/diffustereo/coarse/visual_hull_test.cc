#include "diffustereo/coarse/visual_hull.h"

#include <gtest/gtest.h>

#include "diffustereo/body/test_body.h"
#include "diffustereo/geometry/isosurface.h"
#include "diffustereo/geometry/primitives.h"
#include "diffustereo/geometry/surface_sampling.h"
#include "diffustereo/render/ray_caster.h"
#include "diffustereo/synth/person.h"
#include "diffustereo/util/error.h"

namespace diffustereo {
namespace {

// Inside a closed mesh: odd number of crossings along a ray.
bool Inside(const RayCaster& caster, const Eigen::Vector3d& p) {
  const Eigen::Vector3d dir =
      Eigen::Vector3d(0.577, 0.5771, 0.5772).normalized();
  Eigen::Vector3d origin = p;
  int crossings = 0;
  for (int i = 0; i < 1000; ++i) {
    const RayHit hit = caster.Cast(origin, dir);
    if (!hit.hit) break;
    ++crossings;
    origin = hit.point_in_world + 1e-6 * dir;
  }
  return crossings % 2 == 1;
}

// Share of `points` inside `hull` or within `tolerance` of it.
double Contained(const TriangleMesh& hull, const MatrixX3dR& points,
                 double tolerance) {
  const RayCaster caster(hull);
  int ok = 0;
  for (int i = 0; i < points.rows(); ++i) {
    const Eigen::Vector3d p = points.row(i).transpose();
    ok += Inside(caster, p) || caster.Closest(p).distance_m < tolerance;
  }
  return static_cast<double>(ok) / points.rows();
}

Rig RingRig(int views, int resolution, const Eigen::Vector3d& target) {
  RingRigOptions options;
  options.num_cameras = views;
  options.width = options.height = resolution;
  options.target = target;
  options.height_m = target.y() + 0.3;
  options.radius_m = 2.5;
  options.fov_deg = 50;
  return MakeRingRig(options);
}

std::vector<cv::Mat> Masks(const RayCaster& caster, const Rig& rig) {
  std::vector<cv::Mat> masks;
  RenderOptions render;
  render.normals = render.ids = false;
  for (const Camera& c : rig.cameras)
    masks.push_back(caster.Render(c, render).mask);
  return masks;
}

TEST(VisualHull, SphereHullContainsTheSphere) {
  const Eigen::Vector3d center(0, 1, 0);
  RayCaster sphere;
  sphere.AddSphere(center, 0.4);
  sphere.Commit();
  const Rig rig = RingRig(8, 256, center);
  VisualHullOptions options;
  options.voxel_m = 0.01;
  VisualHullStats stats;
  const TriangleMesh hull =
      VisualHull(rig, Masks(sphere, rig), options, &stats);
  EXPECT_GT(SignedVolume(hull), 4.0 / 3.0 * M_PI * std::pow(0.4, 3));
  const TriangleMesh reference = MakeIcosphere(4, 0.4, center);
  EXPECT_GE(Contained(hull, SampleSurface(reference, 3000, 1), 0.0), 0.999);
  // The ring carves the equator to a circumscribed 8-gon: equator points
  // lie within r (1 / cos(22.5 deg) - 1) = 3.3 cm of the hull, 1.7 cm on
  // average.
  const RayCaster hull_caster(hull);
  double sum = 0;
  for (int a = 0; a < 64; ++a) {
    const double t = a * M_PI / 32;
    const Eigen::Vector3d p =
        center + 0.4 * Eigen::Vector3d(std::cos(t), 0, std::sin(t));
    const double d = hull_caster.Closest(p).distance_m;
    EXPECT_LT(d, 0.04);
    sum += d;
  }
  EXPECT_LT(sum / 64, 0.02);
}

TEST(VisualHull, GeneratedPersonIsContained) {
  const BodyModel& body = BundledBody();
  PersonOptions person_options;
  person_options.subdivisions = 1;
  const Person person = GeneratePerson(body, 1001, person_options);
  const RayCaster caster(person.mesh);
  const Rig rig = RingRig(8, 512, {0, 0.9, 0});
  VisualHullOptions options;
  options.voxel_m = 0.006;
  const TriangleMesh hull = VisualHull(rig, Masks(caster, rig), options);
  EXPECT_GE(Contained(hull, SampleSurface(person.mesh, 5000, 2), 0.002), 0.99);
}

TEST(VisualHull, LowResolutionRigsGetCoarserVoxels) {
  // 2.5 m away with a 50 degree field of view: a pixel covers 2.3 mm at
  // 1024 pixels, 4.6 mm at 512 and 18.2 mm at 128.
  VisualHullOptions options;
  const Eigen::Vector3d target(0, 1, 0);
  EXPECT_EQ(HullVoxel(RingRig(8, 1024, target), options), options.voxel_m);
  EXPECT_EQ(HullVoxel(RingRig(8, 512, target), options), options.voxel_m);
  const double footprint = 2.5 * 2 * std::tan(25 * M_PI / 180) / 128;
  EXPECT_NEAR(HullVoxel(RingRig(8, 128, target), options), 0.5 * footprint,
              0.1 * footprint);
  options.voxel_footprints = 0;  // the fixed spacing
  EXPECT_EQ(HullVoxel(RingRig(8, 128, target), options), options.voxel_m);
}

TEST(VisualHull, BadMasksAreRefused) {
  RayCaster sphere;
  sphere.AddSphere({0, 1, 0}, 0.3);
  sphere.Commit();
  const Rig rig = RingRig(4, 96, {0, 1, 0});
  std::vector<cv::Mat> masks = Masks(sphere, rig);
  VisualHullOptions options;
  options.voxel_m = 0.02;
  std::vector<cv::Mat> empty = masks;
  empty[2] = masks[2].clone();
  empty[2].setTo(0);
  try {
    VisualHull(rig, empty, options);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(rig.cameras[2].name),
              std::string::npos);
    EXPECT_NE(std::string(e.what()).find("empty"), std::string::npos);
  }
  // Silhouettes that cannot come from one object: a corner blob in view 1.
  std::vector<cv::Mat> apart = masks;
  apart[1] = masks[1].clone();
  apart[1].setTo(0);
  apart[1](cv::Rect(0, 0, 6, 6)).setTo(255);
  try {
    VisualHull(rig, apart, options);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("in common"), std::string::npos);
  }
  // One wrong view is survived when allowed.
  options.allowed_disagreeing_views = 1;
  EXPECT_GT(VisualHull(rig, apart, options).NumFaces(), 100);
}

}  // namespace
}  // namespace diffustereo
