#include <fmt/format.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "diffustereo/body/body_model.h"
#include "diffustereo/body/test_body.h"
#include "diffustereo/geometry/isosurface.h"
#include "diffustereo/geometry/manifold.h"
#include "diffustereo/io/capture.h"
#include "diffustereo/io/mesh_io.h"
#include "diffustereo/render/ray_caster.h"
#include "diffustereo/synth/mannequin.h"
#include "diffustereo/synth/person.h"
#include "diffustereo/synth/synth_capture.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/testing.h"

namespace diffustereo {
namespace {

// Small, fast people: one subdivision level.
PersonOptions FastPerson() {
  PersonOptions options;
  options.subdivisions = 1;
  return options;
}

TEST(Person, HeightFeetAndDetail) {
  const Person person = GeneratePerson(BundledBody(), 11, FastPerson());
  const TriangleMesh& mesh = person.mesh;
  EXPECT_EQ(mesh.NumFaces(), 4 * 2 * 13378);
  EXPECT_EQ(static_cast<int>(person.face_region.size()), mesh.NumFaces());
  EXPECT_NEAR(mesh.MinCorner().y(), 0.0, 1e-12);  // feet on the floor
  EXPECT_NEAR(0.5 * (mesh.MinCorner().x() + mesh.MaxCorner().x()), 0, 1e-12);
  // Standing height within the range, allowing for pose and hair.
  const double top = mesh.MaxCorner().y();
  EXPECT_GT(top, 1.2);
  EXPECT_LT(top, 2.3);
  EXPECT_GE(person.height_m, 1.5);
  EXPECT_LE(person.height_m, 1.95);
  // Clothing regions exist.
  int counts[kNumRegions] = {};
  for (uint8_t r : person.face_region) ++counts[r];
  EXPECT_GT(counts[static_cast<int>(Region::kTop)], 1000);
  EXPECT_GT(counts[static_cast<int>(Region::kBottom)], 1000);
  EXPECT_GT(counts[static_cast<int>(Region::kSkin)], 1000);
}

TEST(Person, DefaultHasAtLeast300kTriangles) {
  const Person person = GeneratePerson(BundledBody(), 3);
  EXPECT_GE(person.mesh.NumFaces(), 300000);
}

TEST(Person, SameSeedSameDifferentSeedDiffers) {
  const Person a = GeneratePerson(BundledBody(), 5, FastPerson());
  const Person b = GeneratePerson(BundledBody(), 5, FastPerson());
  const Person c = GeneratePerson(BundledBody(), 6, FastPerson());
  EXPECT_EQ((a.mesh.vertices - b.mesh.vertices).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_EQ(a.description, b.description);
  // Shape and pose differ: the same vertex moves by centimetres.
  const double moved =
      (a.mesh.vertices - c.mesh.vertices).rowwise().norm().maxCoeff();
  EXPECT_GT(moved, 0.05);
  EXPECT_NE(a.height_m, c.height_m);
}

TEST(Person, ClothesDisplaceFromTheBody) {
  PersonOptions bare = FastPerson();
  bare.clothes = false;
  const Person naked = GeneratePerson(BundledBody(), 8, bare);
  const Person dressed = GeneratePerson(BundledBody(), 8, FastPerson());
  ASSERT_EQ(naked.mesh.NumVertices(), dressed.mesh.NumVertices());
  // Both are placed by their own bounds; compare shapes after removing the
  // mean offset.
  const Eigen::RowVector3d shift =
      (dressed.mesh.vertices - naked.mesh.vertices).colwise().mean();
  const Eigen::VectorXd d =
      ((dressed.mesh.vertices.rowwise() - shift) - naked.mesh.vertices)
          .rowwise()
          .norm();
  int displaced = 0;
  for (int i = 0; i < d.size(); ++i) displaced += d[i] > 0.002;
  EXPECT_GT(displaced, d.size() / 4);
  EXPECT_LT(d.maxCoeff(), 0.15);  // loose, but garments, not balloons
}

// Renders a small capture once for the capture tests below.
struct SmallCapture {
  fs::path dir;
  SynthResult result;
};
const SmallCapture& Small() {
  static const SmallCapture capture = [] {
    SmallCapture c;
    c.dir = TestDir("small") / "capture";
    SynthOptions options;
    options.seed = 21;
    options.views = 4;
    options.resolution = 256;
    options.supersample = 1;
    options.extra_angles_deg = {20};
    options.person = FastPerson();
    c.result = SynthesizeCapture(&BundledBody(), options, c.dir);
    return c;
  }();
  return capture;
}

TEST(Mannequin, ClosedStandingSeededAndPatterned) {
  MannequinOptions o;
  o.voxel_m = 0.01;  // coarse grid: fast, same shape
  const TriangleMesh a = MakeMannequin(5, o), b = MakeMannequin(5, o),
                     c = MakeMannequin(6, o);
  EXPECT_TRUE(AnalyzeTopology(a).IsClosedManifold());
  EXPECT_GT(SignedVolume(a), 0.03);  // outward, about 45 litres
  EXPECT_LT(SignedVolume(a), 0.09);
  EXPECT_TRUE(a.vertices == b.vertices);  // same seed, same mannequin
  EXPECT_FALSE(a.vertices.rows() == c.vertices.rows() &&
               a.vertices == c.vertices);
  // Feet on the floor (within a voxel), standing 1.45-1.80 m tall.
  EXPECT_NEAR(a.MinCorner().y(), 0.0, o.voxel_m);
  EXPECT_GT(a.MaxCorner().y(), 1.45);
  EXPECT_LT(a.MaxCorner().y(), 1.80);
  // Colours in range, and a pattern to match on (not one flat colour).
  ASSERT_EQ(a.vertex_colors.rows(), a.NumVertices());
  EXPECT_GE(a.vertex_colors.minCoeff(), 0.0);
  EXPECT_LE(a.vertex_colors.maxCoeff(), 1.0);
  const Eigen::RowVector3d mean = a.vertex_colors.colwise().mean();
  const double spread = std::sqrt(
      (a.vertex_colors.rowwise() - mean).rowwise().squaredNorm().mean());
  EXPECT_GT(spread, 0.05);
  // The skirt adds volume around the legs.
  o.skirt = true;
  EXPECT_GT(SignedVolume(MakeMannequin(5, o)), SignedVolume(a) + 0.02);
}

TEST(SynthCapture, MaskIsDepthPositiveAndEveryViewSeesThePerson) {
  const Capture capture = ReadCapture(Small().dir);
  ASSERT_EQ(capture.rig.cameras.size(), 5u);
  for (size_t i = 0; i < capture.rig.cameras.size(); ++i) {
    const cv::Mat mask = capture.LoadMask(static_cast<int>(i));
    const cv::Mat depth = capture.LoadGtDepth(static_cast<int>(i));
    cv::Mat positive = depth > 0;
    EXPECT_EQ(cv::countNonZero(positive != mask), 0);
    EXPECT_GT(cv::countNonZero(mask), 1000);
    // The person is framed: no mask pixel on the image border.
    EXPECT_EQ(cv::countNonZero(mask.row(0)) + cv::countNonZero(mask.col(0)) +
                  cv::countNonZero(mask.row(mask.rows - 1)) +
                  cv::countNonZero(mask.col(mask.cols - 1)),
              0);
  }
}

TEST(SynthCapture, PointSeenInTwoViewsBackProjectsToTheSamePlace) {
  // Each pixel of view 0 back-projects (cameras.json + gt depth) to a point;
  // where view extra20 sees that point, its ray through the point must meet
  // the ground-truth mesh there. No interpolation is involved.
  const Capture capture = ReadCapture(Small().dir);
  const RayCaster gt(ReadMesh(capture.GtMeshPath()));
  const Camera& a = capture.rig.cameras[0];
  const int extra = capture.rig.Find("extra20");
  ASSERT_GE(extra, 0);
  const Camera& b = capture.rig.cameras[extra];
  const cv::Mat depth_a = capture.LoadGtDepth(0);
  int seen = 0, agree = 0;
  for (int y = 0; y < depth_a.rows; ++y) {
    for (int x = 0; x < depth_a.cols; ++x) {
      const float za = depth_a.at<float>(y, x);
      if (za <= 0) continue;
      const Eigen::Vector3d p = a.Unproject({x, y}, za);
      Eigen::Vector2d q;
      if (!b.ProjectIfInFront(p, &q) || q.x() < 0 || q.y() < 0 ||
          q.x() > b.width - 1 || q.y() > b.height - 1)
        continue;
      const Eigen::Vector3d ray = b.PixelRay(q);
      const double to_p = (p - b.Center()).norm();
      const RayHit hit = gt.Cast(b.Center(), ray);
      ASSERT_TRUE(hit.hit);
      if (hit.distance_m < to_p - 0.005) continue;  // occluded in b
      ++seen;
      agree += (hit.point_in_world - p).norm() < 1e-3;
    }
  }
  ASSERT_GT(seen, 2000);
  EXPECT_GT(static_cast<double>(agree) / seen, 0.995);
}

// Two views at 96^2 of person 4: the cheapest full capture.
SynthOptions TinySynth() {
  SynthOptions options;
  options.seed = 4;
  options.views = 2;
  options.resolution = 96;
  options.supersample = 1;
  options.person = FastPerson();
  return options;
}

TEST(SynthCapture, SameSeedGivesIdenticalFiles) {
  SynthOptions options = TinySynth();
  const fs::path a = TestDir("same_a") / "capture",
                 b = TestDir("same_b") / "capture";
  SynthesizeCapture(&BundledBody(), options, a);
  SynthesizeCapture(&BundledBody(), options, b);
  for (const char* file :
       {"cameras.json", "images/cam00.png", "masks/cam01.png",
        "gt/depth/cam00.tiff", "gt/mesh.ply"})
    EXPECT_EQ(ReadFile(a / file), ReadFile(b / file)) << file;
  options.seed = 5;
  const fs::path c = TestDir("same_c") / "capture";
  SynthesizeCapture(&BundledBody(), options, c);
  EXPECT_NE(ReadFile(a / "images/cam00.png"), ReadFile(c / "images/cam00.png"));
}

TEST(SynthCapture, CalibNoiseMovesCamerasButNotImages) {
  SynthOptions options = TinySynth();
  options.calib_noise_mm = 2;
  options.calib_noise_deg = 0.1;
  const fs::path dir = TestDir("calib") / "capture";
  SynthesizeCapture(&BundledBody(), options, dir);
  const Rig noisy = ReadCamerasJson(dir / "cameras.json");
  const Rig truth = ReadCamerasJson(dir / "gt" / "cameras_true.json");
  for (size_t i = 0; i < truth.cameras.size(); ++i) {
    EXPECT_NEAR((noisy.cameras[i].Center() - truth.cameras[i].Center()).norm(),
                0.002, 1e-9);
    const Eigen::Matrix3d d =
        noisy.cameras[i].R * truth.cameras[i].R.transpose();
    const double angle = std::acos(std::clamp((d.trace() - 1) / 2, -1.0, 1.0));
    EXPECT_NEAR(angle * 180 / M_PI, 0.1, 1e-6);
  }
}

TEST(SynthCapture, FocalNoiseScalesEachFocalLengthByThePercent) {
  Rig rig;
  for (int i = 0; i < 16; ++i) {
    Camera c;
    c.name = "cam" + std::to_string(i);
    c.width = c.height = 64;
    c.K << 80, 0, 31.5, 0, 80, 31.5, 0, 0, 1;
    c.R.setIdentity();
    c.t = Eigen::Vector3d(i, 0, 3);
    rig.cameras.push_back(c);
  }
  const Rig off = PerturbFocal(rig, 1, 3);
  int longer = 0;
  for (size_t i = 0; i < rig.cameras.size(); ++i) {
    const Eigen::Matrix3d &k = off.cameras[i].K, &k0 = rig.cameras[i].K;
    EXPECT_NEAR(std::abs(k(0, 0) / 80 - 1), 0.01, 1e-12);
    EXPECT_EQ(k(0, 0), k(1, 1));
    EXPECT_EQ(k.col(2), k0.col(2));  // principal point kept
    EXPECT_EQ(off.cameras[i].t, rig.cameras[i].t);
    longer += k(0, 0) > 80;
  }
  // Both signs occur (16 draws).
  EXPECT_GT(longer, 0);
  EXPECT_LT(longer, 16);
}

TEST(SynthCapture, BadInputIsRefusedBeforeWriting) {
  const fs::path dir = TestDir("bad") / "capture";
  SynthOptions options;
  options.resolution = 0;
  EXPECT_THROW(SynthesizeCapture(&BundledBody(), options, dir), Error);
  options.resolution = 9000;
  EXPECT_THROW(SynthesizeCapture(&BundledBody(), options, dir), Error);
  options.resolution = 64;
  options.views = 1;
  EXPECT_THROW(SynthesizeCapture(&BundledBody(), options, dir), Error);
  options.views = 2;
  options.focal_noise_percent = -1;
  EXPECT_THROW(SynthesizeCapture(&BundledBody(), options, dir), Error);
  options.focal_noise_percent = 60;
  EXPECT_THROW(SynthesizeCapture(&BundledBody(), options, dir), Error);
  options.focal_noise_percent = 0;
  options.mesh_path = (dir.parent_path() / "missing_mesh.obj").string();
  EXPECT_THROW(SynthesizeCapture(nullptr, options, dir), Error);
  // A mesh without faces.
  const fs::path empty = TestDir("bad_mesh") / "points.obj";
  WriteFileAtomic(empty, std::string("v 0 0 0\nv 1 0 0\nv 0 1 0\n"));
  options.mesh_path = empty.string();
  EXPECT_THROW(SynthesizeCapture(nullptr, options, dir), Error);
  // A mannequin and a mesh at once; a mannequin of a child's toy's height.
  options.mannequin = true;
  EXPECT_THROW(SynthesizeCapture(nullptr, options, dir), Error);
  options.mesh_path.clear();
  options.mannequin_options.height_m = 0.3;
  EXPECT_THROW(SynthesizeCapture(nullptr, options, dir), Error);
  EXPECT_FALSE(fs::exists(dir));
}

TEST(SynthCapture, RendersAGivenMeshWithItsColours) {
  const fs::path dir = TestDir("given") / "capture";
  TriangleMesh mesh =
      GeneratePerson(BundledBody(), 2, FastPerson()).ColoredMesh();
  const fs::path path = dir.string() + "_mesh.ply";
  WriteMesh(path, mesh);
  SynthOptions options;
  options.mesh_path = path.string();
  options.views = 3;
  options.resolution = 64;
  options.supersample = 1;
  options.noise_sigma = 0;
  const SynthResult result = SynthesizeCapture(nullptr, options, dir);
  EXPECT_EQ(result.num_triangles, mesh.NumFaces());
  const Capture capture = ReadCapture(dir);
  const cv::Mat image = capture.LoadImage(0), mask = capture.LoadMask(0);
  EXPECT_GT(cv::countNonZero(mask), 100);
  // The person is not uniformly grey: colours come through.
  cv::Scalar mean, stddev;
  cv::meanStdDev(image, mean, stddev, mask);
  EXPECT_GT(stddev[0] + stddev[1] + stddev[2], 10.0);
}

}  // namespace
}  // namespace diffustereo

namespace diffustereo {
namespace {

TEST(SynthSequence, FramesShareTheRigAndMoveSmoothlyBetweenKeyframes) {
  const fs::path dir = TestDir("sequence") / "capture";
  SequenceOptions seq;
  seq.synth.seed = 5;
  seq.synth.views = 4;
  seq.synth.resolution = 96;
  seq.synth.person = FastPerson();
  seq.frames = 5;
  seq.keyframe_every = 4;  // frames 0 and 4 are keyframes 0 and 1
  SynthesizeSequence(BundledBody(), seq, dir);
  const std::string rig = ReadFile(dir / "0000" / "cameras.json");
  std::vector<TriangleMesh> meshes;
  for (int f = 0; f < 5; ++f) {
    const fs::path frame = dir / fmt::format("{:04d}", f);
    EXPECT_EQ(ReadFile(frame / "cameras.json"), rig) << "frame " << f;
    meshes.push_back(ReadMesh(frame / "gt" / "mesh.ply"));
    ASSERT_EQ(meshes.back().NumVertices(), meshes[0].NumVertices());
  }
  auto motion = [&](int a, int b) {
    return (meshes[b].vertices - meshes[a].vertices).rowwise().norm().mean();
  };
  const double whole = motion(0, 4);
  EXPECT_GT(whole, 0.01);  // the keyframes differ by centimetres
  double steps = 0;
  for (int f = 0; f < 4; ++f) {
    EXPECT_GT(motion(f, f + 1), 0) << "frame " << f;
    EXPECT_LT(motion(f, f + 1), 0.6 * whole) << "a jump at frame " << f;
    steps += motion(f, f + 1);
  }
  EXPECT_LT(steps, 1.5 * whole);  // no detour between the keyframes
  const auto info = nlohmann::json::parse(ReadFile(dir / "sequence.json"));
  EXPECT_EQ(info["frames"], 5);
  // Resumable and deterministic: a removed frame comes back the same.
  const std::string before = ReadFile(dir / "0002" / "gt" / "mesh.ply");
  fs::remove_all(dir / "0002");
  SynthesizeSequence(BundledBody(), seq, dir);
  EXPECT_EQ(ReadFile(dir / "0002" / "gt" / "mesh.ply"), before);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace diffustereo
