#include <fmt/format.h>
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <filesystem>
#include <random>
#include <sstream>

#include "diffustereo/body/body_fit.h"
#include "diffustereo/body/body_io.h"
#include "diffustereo/body/body_model.h"
#include "diffustereo/body/body_pose.h"
#include "diffustereo/body/clothed_body.h"
#include "diffustereo/body/macros.h"
#include "diffustereo/body/test_body.h"
#include "diffustereo/geometry/point_grid.h"
#include "diffustereo/geometry/primitives.h"
#include "diffustereo/geometry/rig.h"
#include "diffustereo/render/ray_caster.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"

namespace diffustereo {
namespace {

namespace fs = std::filesystem;

Eigen::Matrix3d Turn(const Eigen::Vector3d& axis, double degrees) {
  return Eigen::AngleAxisd(degrees * M_PI / 180, axis.normalized())
      .toRotationMatrix();
}

TEST(BodyModel, LoadsSkeletonWeightsAndTargets) {
  const BodyModel& body = BundledBody();
  EXPECT_EQ(body.base().NumVertices(), 19158);
  EXPECT_EQ(body.base().NumFaces(), 2 * 13378);
  EXPECT_GT(body.bones().size(), 100u);
  for (size_t b = 0; b < body.bones().size(); ++b)
    EXPECT_LT(body.bones()[b].parent, static_cast<int>(b));  // parents first
  EXPECT_EQ(body.TargetNames().size(), 18u);
  // The identity pose leaves the mesh where it is.
  const MatrixX3dR rest = body.Shape({});
  const MatrixX3dR same =
      body.Pose(rest, std::vector<Eigen::Matrix3d>(
                          body.bones().size(), Eigen::Matrix3d::Identity()));
  EXPECT_LT((same - rest).cwiseAbs().maxCoeff(), 1e-9);  // weights sum to 1
}

TEST(Macros, MiddleValuesUseOnlyTheEthnicTargets) {
  const std::map<std::string, double> mid = MacroTargetWeights(BodyMacros{});
  double ethnic = 0;
  for (const auto& [name, w] : mid) {
    if (name.find("young") != std::string::npos &&
        name.find("universal") == std::string::npos &&
        name.find("height") == std::string::npos) {
      ethnic += w;
    } else {
      EXPECT_EQ(w, 0) << name;
    }
  }
  EXPECT_NEAR(ethnic, 1.0, 1e-8);
  BodyMacros tall_male;
  tall_male.male = 1;
  tall_male.height = 1;
  tall_male.muscle = 1;
  tall_male.weight = 0;
  const auto w = MacroTargetWeights(tall_male);
  EXPECT_DOUBLE_EQ(w.at("height-male-young-maxheight"), 1.0);
  EXPECT_DOUBLE_EQ(w.at("height-female-young-maxheight"), 0.0);
  EXPECT_DOUBLE_EQ(w.at("universal-male-young-maxmuscle-minweight"), 1.0);
  BodyMacros bad;
  bad.weight = 1.5;
  EXPECT_THROW(bad.Check(), Error);
}

TEST(BodyPose, WorldTransformMovesVerticesAndJointsAlike) {
  BodyParams params;
  params.bone_rotation.assign(BundledBody().bones().size(),
                              Eigen::Matrix3d::Identity());
  params.bone_rotation[BundledBody().BoneIndex("lowerarm01.L")] =
      Turn(Eigen::Vector3d::UnitX(), 40);
  const PosedBody local = PoseBody(BundledBody(), params);
  params.scale = 0.12;
  params.R = Turn(Eigen::Vector3d(0.2, 1, 0.1), 70);
  params.t = Eigen::Vector3d(0.3, 1.0, -0.2);
  const PosedBody world = PoseBody(BundledBody(), params);
  auto apply = [&](const MatrixX3dR& m) {
    MatrixX3dR out = (m / 0.1 * 0.12) * params.R.transpose();
    out.rowwise() += params.t.transpose();
    return out;
  };
  EXPECT_LT(
      (apply(local.mesh.vertices) - world.mesh.vertices).cwiseAbs().maxCoeff(),
      1e-9);
  EXPECT_LT((apply(local.bone_heads) - world.bone_heads).cwiseAbs().maxCoeff(),
            1e-9);
  // A bone's head stays put when the bone itself turns: the elbow does not
  // move when only the forearm rotates.
  const int elbow = BundledBody().BoneIndex("lowerarm01.L");
  BodyParams rest;
  EXPECT_LT((PoseBody(BundledBody(), rest).bone_heads.row(elbow) -
             local.bone_heads.row(elbow))
                .norm(),
            1e-9);
}

TEST(BodyPose, SelfPenetrationFindsALimbThroughTheTorso) {
  BodyParams params;
  params.bone_rotation.assign(BundledBody().bones().size(),
                              Eigen::Matrix3d::Identity());
  const double rest = SelfPenetrationShare(PoseBody(BundledBody(), params));
  // The left upper arm swung down into the chest.
  params.bone_rotation[BundledBody().BoneIndex("upperarm01.L")] =
      Turn(Eigen::Vector3d::UnitZ(), -90);
  const double through = SelfPenetrationShare(PoseBody(BundledBody(), params));
  EXPECT_LT(rest, 0.002);    // measured 0.0006
  EXPECT_GT(through, 0.02);  // measured 0.0287
}

TEST(PointGrid, NearestAgreesWithBruteForce) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1, 1);
  MatrixX3dR points(500, 3);
  for (int i = 0; i < points.rows(); ++i)
    points.row(i) << u(rng), u(rng), u(rng);
  const PointGrid grid(points, 0.1);
  for (int q = 0; q < 200; ++q) {
    const Eigen::Vector3d p(u(rng), u(rng), u(rng));
    int brute = -1;
    double best = 0.25 * 0.25;
    for (int i = 0; i < points.rows(); ++i) {
      const double d2 = (points.row(i).transpose() - p).squaredNorm();
      if (d2 <= best) {
        best = d2;
        brute = i;
      }
    }
    EXPECT_EQ(grid.Nearest(p, 0.25), brute);
    EXPECT_EQ(grid.AnyWithin(p, 0.25), brute >= 0);
  }
}

TEST(ClothedBody, OffsetsFollowTheSurfaceAndSpreadSmoothlyWhereUnseen) {
  // A "body" sphere of 0.2 m seen as a sphere of 0.21 m on its upper half.
  const TriangleMesh body = MakeIcosphere(4, 0.2, Eigen::Vector3d::Zero());
  std::vector<Eigen::Vector3d> p, n;
  std::mt19937 rng(5);
  std::normal_distribution<double> g;
  while (p.size() < 20000) {
    const Eigen::Vector3d d =
        Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
    if (d.y() < 0.2) continue;
    p.push_back(0.21 * d);
    n.push_back(d);
  }
  MatrixX3dR points(p.size(), 3), normals(p.size(), 3);
  for (size_t i = 0; i < p.size(); ++i) {
    points.row(i) = p[i].transpose();
    normals.row(i) = n[i].transpose();
  }
  ClothedBodyOptions options;
  options.subdivisions = 0;
  const ClothedBody clothed = MakeClothedBody(body, points, normals, options);
  ASSERT_EQ(clothed.mesh.NumVertices(), body.NumVertices());
  double seen_error = 0;
  int seen = 0;
  for (int v = 0; v < clothed.mesh.NumVertices(); ++v) {
    const Eigen::Vector3d q = clothed.mesh.vertices.row(v).transpose();
    const double offset = q.norm() - 0.2;
    if (q.y() > 0.1) {  // well inside the seen part
      EXPECT_TRUE(clothed.observed[v]);
      seen_error += std::abs(offset - 0.01);
      ++seen;
    }
    // Unseen: the seen offset carried on smoothly (no step, no overshoot).
    EXPECT_GT(offset, 0.008);
    EXPECT_LT(offset, 0.0105);
  }
  EXPECT_LT(seen_error / seen, 0.0007);  // measured 0.1 mm
}

// An unclothed body in a known pose, seen by a ring of 8 cameras: the fit
// finds its joints (a known answer: the same body model).
struct RenderedBody {
  BodyParams truth;
  PosedBody body;
  BodyFitInput input;
};

RenderedBody RenderBody(int size_px) {
  RenderedBody r;
  const BodyModel& model = BundledBody();
  BodyParams& p = r.truth;
  p.macros.male = 0.8;
  p.macros.muscle = 0.65;
  p.macros.weight = 0.35;
  p.macros.height = 0.6;
  p.bone_rotation.assign(model.bones().size(), Eigen::Matrix3d::Identity());
  auto set = [&](const char* bone, const Eigen::Matrix3d& R) {
    p.bone_rotation[model.BoneIndex(bone)] = R;
  };
  const Eigen::Vector3d X = Eigen::Vector3d::UnitX(),
                        Y = Eigen::Vector3d::UnitY(),
                        Z = Eigen::Vector3d::UnitZ();
  set("upperarm01.L", Turn(Z, 25) * Turn(X, -20));
  set("lowerarm01.L", Turn(X, -35));
  set("upperarm01.R", Turn(Z, -10));
  set("upperleg01.L", Turn(X, -15));
  set("lowerleg01.L", Turn(X, 20));
  set("spine02", Turn(Y, 8));
  set("head", Turn(Y, -15));
  p.scale = 0.105;
  p.R = Turn(Y, 40);
  p.t = Eigen::Vector3d(0.1, 0.9, -0.05);
  r.body = PoseBody(model, p);
  const TriangleMesh mesh = RemoveUnreferencedVertices(r.body.mesh);
  RingRigOptions ring;
  ring.width = ring.height = size_px;
  ring.target = Eigen::Vector3d(0.1, 0.9, -0.05);
  const Rig rig = MakeRingRig(ring);
  const RayCaster caster(mesh);
  std::vector<Eigen::Vector3d> points, normals;
  for (const Camera& camera : rig.cameras) {
    const RenderedView view = caster.Render(camera);
    r.input.cameras.push_back(camera);
    r.input.masks.push_back(view.mask);
    for (int y = 0; y < view.depth_m.rows; y += 2)
      for (int x = 0; x < view.depth_m.cols; x += 2) {
        const float d = view.depth_m.at<float>(y, x);
        if (d <= 0) continue;
        points.push_back(camera.Unproject(Eigen::Vector2d(x, y), d));
        const cv::Vec3f nv = view.normal_in_world.at<cv::Vec3f>(y, x);
        normals.push_back(Eigen::Vector3d(nv[0], nv[1], nv[2]));
      }
  }
  r.input.points.resize(points.size(), 3);
  r.input.normals.resize(points.size(), 3);
  for (size_t i = 0; i < points.size(); ++i) {
    r.input.points.row(i) = points[i].transpose();
    r.input.normals.row(i) = normals[i].transpose();
  }
  r.input.extent = mesh.vertices;
  return r;
}

std::map<std::string, Eigen::Vector3d> Joints(const BodyParams& params) {
  std::map<std::string, Eigen::Vector3d> joints;
  const PosedBody posed = PoseBody(BundledBody(), params);
  for (size_t b = 0; b < BundledBody().bones().size(); ++b)
    joints[BundledBody().bones()[b].name] = posed.bone_heads.row(b).transpose();
  return joints;
}

TEST(BodyFit, FindsTheJointsOfAnUnclothedBody) {
  const RenderedBody r = RenderBody(256);
  const BodyFit fit = FitBody(BundledBody(), r.input);
  EXPECT_TRUE(fit.used) << fit.reason;
  const BodyJointErrors e = CompareJoints(Joints(fit.params), Joints(r.truth));
  std::string detail;
  for (const auto& [name, mm] : e.joint_mm)
    detail += fmt::format(" {} {:.1f}", name, mm);
  EXPECT_LT(e.mean_mm, 10.0) << detail;  // measured 4.6
  EXPECT_LT(e.max_mm, 25.0);
  EXPECT_LT(fit.outside_share, 0.01);
  EXPECT_LT(fit.median_distance_m, 0.004);
}

TEST(BodyFit, RejectsASphere) {
  // A 0.5 m ball: no body fits inside its silhouettes and onto its surface.
  const TriangleMesh ball = MakeIcosphere(4, 0.5, Eigen::Vector3d(0, 0.95, 0));
  RingRigOptions ring;
  ring.width = ring.height = 192;
  const Rig rig = MakeRingRig(ring);
  const RayCaster caster(ball);
  BodyFitInput input;
  std::vector<Eigen::Vector3d> points, normals;
  for (const Camera& camera : rig.cameras) {
    const RenderedView view = caster.Render(camera);
    input.cameras.push_back(camera);
    input.masks.push_back(view.mask);
    for (int y = 0; y < view.depth_m.rows; y += 3)
      for (int x = 0; x < view.depth_m.cols; x += 3) {
        const float d = view.depth_m.at<float>(y, x);
        if (d <= 0) continue;
        points.push_back(camera.Unproject(Eigen::Vector2d(x, y), d));
        const cv::Vec3f nv = view.normal_in_world.at<cv::Vec3f>(y, x);
        normals.push_back(Eigen::Vector3d(nv[0], nv[1], nv[2]));
      }
  }
  input.points.resize(points.size(), 3);
  input.normals.resize(points.size(), 3);
  for (size_t i = 0; i < points.size(); ++i) {
    input.points.row(i) = points[i].transpose();
    input.normals.row(i) = normals[i].transpose();
  }
  const BodyFit fit = FitBody(BundledBody(), input);
  EXPECT_FALSE(fit.used);
  EXPECT_FALSE(fit.reason.empty());
}

TEST(BodyFit, BadInputIsAClearError) {
  BodyFitInput input;
  EXPECT_THROW(FitBody(BundledBody(), input), Error);  // no cameras
  RenderedBody r = RenderBody(64);
  r.input.masks.pop_back();
  EXPECT_THROW(FitBody(BundledBody(), r.input), Error);  // a mask missing
  r = RenderBody(64);
  r.input.points(3, 1) = std::nan("");
  EXPECT_THROW(FitBody(BundledBody(), r.input), Error);
}

TEST(BodyFiles, JsonJointsAndBvhOfOneFrame) {
  const fs::path dir =
      fs::temp_directory_path() / ("ds_body_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  BodyParams p;
  p.bone_rotation.assign(BundledBody().bones().size(),
                         Eigen::Matrix3d::Identity());
  p.bone_rotation[BundledBody().BoneIndex("upperleg01.R")] =
      Turn(Eigen::Vector3d::UnitX(), 30);
  p.t = Eigen::Vector3d(1, 2, 3);
  WriteFileAtomic(dir / "body.json", BodyJson(BundledBody(), p).dump());
  const auto joints = ReadBodyJoints(dir / "body.json");
  const auto expected = Joints(p);
  ASSERT_EQ(joints.size(), expected.size());
  EXPECT_LT((joints.at("lowerleg01.R") - expected.at("lowerleg01.R")).norm(),
            1e-9);
  EXPECT_EQ(CompareJoints(joints, expected).max_mm, 0);
  WriteBodyBvh(dir / "body.bvh", BundledBody(), p);
  std::istringstream bvh(ReadFile(dir / "body.bvh"));
  std::string word;
  int joints_written = 0, values = 0;
  bool motion = false;
  std::string line;
  while (std::getline(bvh, line)) {
    std::istringstream words(line);
    words >> word;
    if (word == "ROOT" || word == "JOINT") ++joints_written;
    if (word == "MOTION") motion = true;
    if (motion && word != "MOTION" && word != "Frames:" && word != "Frame") {
      ++values;  // the first word of the frame line
      while (words >> word) ++values;
    }
  }
  EXPECT_EQ(joints_written, static_cast<int>(BundledBody().bones().size()));
  EXPECT_EQ(values, 3 + 3 * joints_written);
  WriteFileAtomic(dir / "bad.json", "{\"joints\": 3}");
  EXPECT_THROW(ReadBodyJoints(dir / "bad.json"), Error);
  EXPECT_THROW(ReadBodyJoints(dir / "missing.json"), Error);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace diffustereo
