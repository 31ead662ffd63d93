#include "diffustereo/coarse/mvs.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <opencv2/imgproc.hpp>
#include <random>

#include "diffustereo/coarse/coarse_stage.h"
#include "diffustereo/coarse/visual_hull.h"
#include "diffustereo/eval/mesh_metrics.h"
#include "diffustereo/fusion/fusion.h"
#include "diffustereo/geometry/primitives.h"
#include "diffustereo/render/capture_writer.h"
#include "diffustereo/render/ray_caster.h"
#include "diffustereo/synth/test_scene.h"
#include "diffustereo/util/error.h"

namespace diffustereo {
namespace {

using Scene = TestScene;

// With one 8-bit level of sensor noise.
Scene RenderScene(const Rig& rig, const TriangleMesh& mesh, bool textured,
                  uint32_t noise_seed = 1) {
  TestSceneOptions options;
  options.textured = textured;
  options.noise_sigma = 1.0;
  options.noise_seed = noise_seed;
  return RenderTestScene(rig, mesh, options);
}

TriangleMesh Sphere() { return MakeIcosphere(6, 0.3, {0, 0.95, 0}); }

BandFunction HullBandsOf(const TriangleMesh& hull, const MvsOptions& o) {
  return [&hull, o](const std::vector<Camera>& cameras,
                    std::vector<cv::Mat>* near, std::vector<cv::Mat>* far) {
    HullBands(cameras, hull, o, near, far);
  };
}

// Errors (metres) of the consistent depths against the exact depth rendered
// at the matching resolution.
struct DepthErrors {
  double median = 0, p90 = 0, share = 0;  // share of the object's pixels
};
DepthErrors Errors(const Scene& s, const MvsResult& r) {
  const RayCaster caster(s.mesh);
  RenderOptions render;
  render.normals = render.ids = false;
  std::vector<double> e;
  int64_t object = 0;
  for (size_t v = 0; v < r.cameras.size(); ++v) {
    const cv::Mat gt = caster.Render(r.cameras[v], render).depth_m;
    object += cv::countNonZero(gt > 0);
    for (int y = 0; y < gt.rows; ++y)
      for (int x = 0; x < gt.cols; ++x) {
        const float d = r.depth_m[v].at<float>(y, x), g = gt.at<float>(y, x);
        if (d > 0 && g > 0) e.push_back(std::abs(d - g));
      }
  }
  DepthErrors out;
  if (e.empty()) return out;
  std::sort(e.begin(), e.end());
  out.median = e[e.size() / 2];
  out.p90 = e[e.size() * 9 / 10];
  out.share = static_cast<double>(e.size()) / object;
  return out;
}

MvsOptions FullScale() {
  MvsOptions o;
  o.scale = 1.0;
  return o;
}

TEST(Mvs, ScaledCameraKeepsPixelCentres) {
  const Camera c = TestRing(8, 200).cameras[0];
  const Camera h = ScaledCamera(c, 0.5);
  EXPECT_EQ(h.width, 100);
  const Eigen::Vector3d p = c.Unproject({20, 30}, 2.0);
  const Eigen::Vector2d q = h.Project(p);
  EXPECT_NEAR(q.x(), (20 + 0.5) * 0.5 - 0.5, 1e-9);
  EXPECT_NEAR(q.y(), (30 + 0.5) * 0.5 - 0.5, 1e-9);
}

TEST(Mvs, TexturedSphereInItsVisualHullIsRecoveredSubMillimetre) {
  const Scene s = RenderScene(TestRing(8, 256), Sphere(), true, 2);
  VisualHullOptions hull_options;
  hull_options.voxel_m = 0.006;
  const TriangleMesh hull = VisualHull(s.rig, s.masks, hull_options);
  const MvsOptions o = FullScale();
  const MvsResult r = MatchViews(s.rig, s.images, HullBandsOf(hull, o), o);
  const DepthErrors e = Errors(s, r);
  // Pixel footprint at the sphere: 1.9 mm.
  EXPECT_LT(e.median, 0.0005);
  EXPECT_LT(e.p90, 0.0015);
  EXPECT_GT(e.share, 0.5);
}

TEST(Mvs, TexturedPlaneInABandIsRecoveredSubMillimetre) {
  // A plane facing camera 0, seen by it and its two ring neighbours; the
  // band is +-4 cm around a coarse plane 2 cm in front and tilted.
  Rig rig = TestRing(8, 256);
  rig.cameras = {rig.cameras[7], rig.cameras[0], rig.cameras[1]};
  const Eigen::Vector3d centre(0.05, 0.95, 0.1);
  const Eigen::Vector3d normal = Eigen::Vector3d(0.2, 0.1, 1).normalized();
  const Eigen::Vector3d u = Eigen::Vector3d::UnitY().cross(normal).normalized();
  const Scene s = RenderScene(
      rig, MakeRectangle(centre, u, normal.cross(u), 0.35, 0.35), true);
  const Eigen::Vector3d tilted =
      (normal + Eigen::Vector3d(0.05, 0, 0)).normalized();
  const Eigen::Vector3d tu =
      Eigen::Vector3d::UnitY().cross(tilted).normalized();
  const TriangleMesh coarse_plane =
      MakeRectangle(centre + 0.02 * normal, tu, tilted.cross(tu), 0.34, 0.34);
  const MvsOptions o = FullScale();
  const MvsResult r = MatchViews(
      s.rig, s.images,
      [&](const std::vector<Camera>& cams, std::vector<cv::Mat>* near,
          std::vector<cv::Mat>* far) {
        std::vector<cv::Mat> coarse;
        const RayCaster caster(coarse_plane);
        RenderOptions render;
        render.normals = render.ids = false;
        for (const Camera& c : cams)
          coarse.push_back(caster.Render(c, render).depth_m);
        DepthBands(coarse, 0.04, near, far);
      },
      o);
  const DepthErrors e = Errors(s, r);
  EXPECT_LT(e.median, 0.0005);
  EXPECT_LT(e.p90, 0.0012);
  EXPECT_GT(e.share, 0.5);
}

MeshMetrics Against(const TriangleMesh& mesh, const TriangleMesh& truth) {
  MeshEvalOptions o;
  o.samples = 20000;
  return EvaluateMesh(mesh, truth, o);
}

// The coarse stage on `s` with `rig` (possibly not the rig that rendered
// it) and `masks`: hull, matching, fusion.
struct CoarseRun {
  TriangleMesh hull, coarse;
  MvsResult match;
};
CoarseRun RunOn(const Scene& s, const Rig& rig,
                const std::vector<cv::Mat>& masks, int disagree = 0) {
  CoarseOptions o;
  o.hull.voxel_m = 0.006;
  o.hull.allowed_disagreeing_views = disagree;
  o.mvs.scale = 1.0;
  CoarseRun r;
  r.hull = VisualHull(rig, masks, o.hull);
  r.match = MatchViews(rig, s.images, HullBandsOf(r.hull, o.mvs), o.mvs);
  r.coarse = CoarseFromMatches(rig, r.match, r.hull, o);
  return r;
}

TEST(Mvs, UntexturedSphereInventsNothing) {
  const Scene s = RenderScene(TestRing(8, 256), Sphere(), false);
  const CoarseRun r = RunOn(s, s.rig, s.masks);
  // Shading and sensor noise give too few consistent matches to build on,
  // so nothing is invented: the coarse mesh is the hull.
  EXPECT_LT(
      static_cast<double>(r.match.stats.consistent) / r.match.stats.pixels,
      CoarseOptions().min_consistent_share);
  const MeshMetrics hull = Against(r.hull, s.mesh);
  const MeshMetrics coarse = Against(r.coarse, s.mesh);
  EXPECT_LT(coarse.chamfer_mm, hull.chamfer_mm * 1.05 + 0.2)
      << "hull " << hull.chamfer_mm << " mm";
}

// One test (one process: ctest runs each test alone) for both faults, so
// that the run with the right rig and masks is shared.
TEST(Mvs, AWrongMaskOrAMiscalibratedCameraDoesNotPullTheMeshAway) {
  const Scene s = RenderScene(TestRing(8, 256), Sphere(), true);
  const CoarseRun good = RunOn(s, s.rig, s.masks, 1);
  const double good_mm = Against(good.coarse, s.mesh).chamfer_mm;
  {
    // Camera 3's mask loses a 30-pixel bite at the sphere's rim; a hull
    // that survives one bad mask keeps the band, and matching finds the
    // sphere.
    std::vector<cv::Mat> masks = s.masks;
    const cv::Moments mo = cv::moments(masks[3], true);
    const cv::Rect box = cv::boundingRect(masks[3]);
    cv::circle(masks[3], cv::Point(box.x + 5, mo.m01 / mo.m00), 30,
               cv::Scalar(0), cv::FILLED);
    const CoarseRun r = RunOn(s, s.rig, masks, 1);
    const double hull_mm = Against(r.hull, s.mesh).chamfer_mm;
    const double mm = Against(r.coarse, s.mesh).chamfer_mm;
    EXPECT_LT(mm, 1.2 * good_mm + 0.3) << "with the right mask " << good_mm;
    EXPECT_LT(mm, 0.5 * hull_mm) << "hull " << hull_mm << " mm";
  }
  {
    // Camera 5 is turned by 0.3 degrees about its x axis in the rig the
    // stage is given (the images are from the true rig: they move ~2 px
    // across the epipolar lines): the mesh stays where the right rig puts
    // it.
    Rig wrong = s.rig;
    wrong.cameras[5].R =
        Eigen::AngleAxisd(0.3 * M_PI / 180, Eigen::Vector3d::UnitX())
            .toRotationMatrix() *
        wrong.cameras[5].R;
    const CoarseRun r = RunOn(s, wrong, s.masks, 1);
    const double mm = Against(r.coarse, s.mesh).chamfer_mm;
    EXPECT_LT(mm, 1.2 * good_mm + 0.3) << "with the right rig " << good_mm;
    EXPECT_LT(mm, 0.5 * Against(r.hull, s.mesh).chamfer_mm);
  }
}

TEST(Mvs, UnmatchedMaskIsWhereTheMatcherSearchedButKeptNothing) {
  // One row per status, at half size: upsampled by nearest neighbour.
  cv::Mat status(7, 4, CV_8U);
  for (int s = 0; s < 7; ++s) status.row(s).setTo(s);
  const cv::Mat mask = UnmatchedMask(status, cv::Size(8, 14));
  ASSERT_EQ(mask.size(), cv::Size(8, 14));
  for (int y = 0; y < 14; ++y) {
    const auto s = static_cast<MatchStatus>(y / 2);
    const bool unmatched =
        s != MatchStatus::kNoSearch && s != MatchStatus::kConsistent;
    EXPECT_EQ(cv::countNonZero(mask.row(y)), unmatched ? 8 : 0) << "row " << y;
  }
}

TEST(Mvs, BadOptionsAreRefused) {
  MvsOptions o;
  o.window_radius = 0;
  EXPECT_THROW(o.Check(), Error);
  o = MvsOptions();
  o.scale = 2;
  EXPECT_THROW(o.Check(), Error);
  o = MvsOptions();
  o.consistency_m = 0;
  EXPECT_THROW(o.Check(), Error);
}

}  // namespace
}  // namespace diffustereo
