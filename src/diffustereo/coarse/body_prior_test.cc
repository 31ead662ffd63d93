#include "diffustereo/coarse/body_prior.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <random>

#include "diffustereo/body/body_pose.h"
#include "diffustereo/body/test_body.h"
#include "diffustereo/coarse/coarse_stage.h"
#include "diffustereo/geometry/point_grid.h"
#include "diffustereo/geometry/primitives.h"
#include "diffustereo/geometry/subdivision.h"
#include "diffustereo/io/mesh_io.h"
#include "diffustereo/render/ray_caster.h"
#include "diffustereo/synth/synth_capture.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/testing.h"

namespace diffustereo {
namespace {

namespace fs = std::filesystem;

// Random vertex colours on a once-subdivided mesh: texture for matching.
TriangleMesh Textured(const TriangleMesh& mesh, int levels) {
  TriangleMesh out = LoopSubdivide(RemoveUnreferencedVertices(mesh), levels);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(0.1, 0.9);
  out.vertex_colors.resize(out.NumVertices(), 3);
  for (int v = 0; v < out.NumVertices(); ++v) {
    const double g = u(rng);
    out.vertex_colors.row(v) << g, 0.8 * g + 0.1 * u(rng), 1 - g;
  }
  return out;
}

// Which vertices mostly follow one of `bones` (with their children when
// `subtree`).
std::vector<char> Follows(const std::vector<std::string>& bones,
                          bool subtree = true) {
  const BodyModel& model = BundledBody();
  std::vector<char> in_chain(model.bones().size(), 0);
  for (size_t b = 0; b < model.bones().size(); ++b) {
    for (int a = static_cast<int>(b); a >= 0;
         a = subtree ? model.bones()[a].parent : -1)
      for (const std::string& name : bones)
        if (model.bones()[a].name == name) in_chain[b] = 1;
  }
  std::vector<char> out(model.base().NumVertices(), 0);
  for (int v = 0; v < model.base().NumVertices(); ++v) {
    double w = 0;
    for (const auto& [b, weight] : model.Weights(v))
      if (in_chain[b]) w += weight;
    out[v] = w > 0.9;
  }
  return out;
}

// `mesh` (vertex colours) rendered by `synth` from a ring of `views` at
// `resolution` into DIR/capture, and the coarse stage (defaults, no pair
// maps) on it into DIR/with.
struct MeshCapture {
  Capture capture;
  CoarseOptions options;
  CoarseResult with;
};
MeshCapture CoarseOfMesh(const fs::path& dir, const TriangleMesh& mesh,
                         int resolution, int views, uint64_t seed) {
  WriteMesh(dir / "mesh.ply", mesh);
  SynthOptions synth;
  synth.mesh_path = (dir / "mesh.ply").string();
  synth.resolution = resolution;
  synth.supersample = 1;
  synth.views = views;
  synth.seed = seed;
  SynthesizeCapture(nullptr, synth, dir / "capture");
  MeshCapture out{ReadCapture(dir / "capture"), {}, {}};
  out.options.write_pair_maps = false;
  out.with = RunCoarse(out.capture, dir / "with", out.options);
  return out;
}

// Outside `mesh` (closest face's normal side).
bool Outside(const RayCaster& caster, const TriangleMesh& mesh,
             const MatrixX3dR& normals, const Eigen::Vector3d& p) {
  const RayCaster::ClosestPoint c = caster.Closest(p);
  return (p - c.point_in_world).dot(normals.row(c.primitive_id)) > 0;
}

// An unclothed body whose left arm hangs 3 cm from its side: the coarse
// mesh keeps the gap (the clothed body completes the unseen inner sides of
// arm and torso instead of a Poisson bridge).
TEST(BodyPrior, AnArmThreeCentimetresFromTheTorsoKeepsItsGap) {
  const BodyModel& model = BundledBody();
  BodyParams p;
  p.bone_rotation.assign(model.bones().size(), Eigen::Matrix3d::Identity());
  // The arm below the armpit (its upper part meets the torso anyway), and
  // the torso's sides.
  const std::vector<char> arm =
      Follows({"upperarm02.L", "lowerarm01.L", "lowerarm02.L"});
  const std::vector<char> torso_only = Follows(
      {"spine01", "spine02", "spine03", "spine04", "spine05", "root"}, false);
  // Lower the arm (about the body's forward axis) until the gap is 3 cm.
  double gap = 0;
  PosedBody posed;
  double down_deg = 0;
  for (double down = 0; down < 60; down += 1) {
    down_deg = down;
    p.bone_rotation[model.BoneIndex("upperarm01.L")] =
        Eigen::AngleAxisd(-down * M_PI / 180, Eigen::Vector3d::UnitZ())
            .toRotationMatrix();
    p.scale = 0.105;
    posed = PoseBody(model, p);
    std::vector<int> t_ids;
    MatrixX3dR t_points(0, 3);
    for (size_t v = 0; v < torso_only.size(); ++v)
      if (torso_only[v] && model.base().vertices(v, 1) > -1.5) {
        t_points.conservativeResize(t_points.rows() + 1, 3);
        t_points.bottomRows(1) = posed.mesh.vertices.row(v);
      }
    const PointGrid grid(t_points, 0.05);
    gap = 1e9;
    for (size_t v = 0; v < arm.size(); ++v)
      if (arm[v]) {
        const Eigen::Vector3d q = posed.mesh.vertices.row(v).transpose();
        const int j = grid.Nearest(q, 0.2);
        if (j >= 0)
          gap = std::min(gap, (t_points.row(j).transpose() - q).norm());
      }
    if (gap <= 0.03) break;
  }
  ASSERT_NEAR(gap, 0.03, 0.004) << "arm lowered by " << down_deg;

  const fs::path dir = TestDir("arm");
  MeshCapture run = CoarseOfMesh(dir, Textured(posed.mesh, 1), 384, 8, 4);
  const CoarseResult& with = run.with;
  ASSERT_TRUE(with.body.fit.used) << with.body.fit.reason;

  // Points in the gap: half-way between the inner arm and the torso, where
  // the two are 2.5-8 cm apart.
  const TriangleMesh truth = ReadMesh(dir / "capture" / "gt" / "mesh.ply");
  MatrixX3dR t_points(0, 3);
  for (size_t v = 0; v < torso_only.size(); ++v)
    if (torso_only[v]) {
      t_points.conservativeResize(t_points.rows() + 1, 3);
      t_points.bottomRows(1) = posed.mesh.vertices.row(v);
    }
  const PointGrid grid(t_points, 0.05);
  std::vector<Eigen::Vector3d> gap_points;
  for (size_t v = 0; v < arm.size(); ++v) {
    if (!arm[v]) continue;
    const Eigen::Vector3d q = posed.mesh.vertices.row(v).transpose();
    const int j = grid.Nearest(q, 0.08);
    if (j < 0) continue;
    const Eigen::Vector3d t = t_points.row(j).transpose();
    if ((t - q).norm() >= 0.025) gap_points.push_back(0.5 * (q + t));
  }
  ASSERT_GT(gap_points.size(), 20u);
  auto share_outside = [&](const TriangleMesh& mesh) {
    const RayCaster caster(mesh);
    const MatrixX3dR normals = mesh.FaceNormals();
    int outside = 0;
    for (const Eigen::Vector3d& g : gap_points)
      outside += Outside(caster, mesh, normals, g);
    return static_cast<double>(outside) / gap_points.size();
  };
  // The truth has the gap; the coarse mesh with the prior keeps it.
  EXPECT_GT(share_outside(truth), 0.99);
  const double kept = share_outside(with.mesh);
  EXPECT_GT(kept, 0.9) << gap_points.size();  // measured 1.0 (32 points)
  // Without the prior, Poisson bridges the unseen gap.
  run.options.body.enabled = false;
  const CoarseResult without =
      RunCoarse(run.capture, dir / "without", run.options);
  EXPECT_LT(share_outside(without.mesh), 0.5);  // measured 0.03
}

// A textured ball is no person: the fit is rejected with its reason, and
// the coarse mesh is the one without the prior.
TEST(BodyPrior, ABallGetsNoBodyAndTheSameMesh) {
  const fs::path dir = TestDir("ball");
  // 256 px and 6 views: enough consistent matches that the fit runs (at
  // 192 px and 4 views too few matched, and the fit was never tried).
  MeshCapture run = CoarseOfMesh(
      dir, Textured(MakeIcosphere(3, 0.45, Eigen::Vector3d(0, 0.9, 0)), 2), 256,
      6, 0);
  const CoarseResult& with = run.with;
  EXPECT_FALSE(with.body.fit.used);
  EXPECT_FALSE(with.body.fit.reason.empty());
  run.options.body.enabled = false;
  const CoarseResult without =
      RunCoarse(run.capture, dir / "without", run.options);
  // The same surface (Poisson's parallel solve may order vertices
  // differently): every vertex of one lies on the other.
  EXPECT_EQ(with.mesh.NumFaces(), without.mesh.NumFaces());
  const std::vector<double> d =
      RayCaster(without.mesh).Distances(with.mesh.vertices);
  EXPECT_LT(*std::max_element(d.begin(), d.end()), 1e-6);
  EXPECT_TRUE(fs::exists(dir / "with" / "body.json"));
  EXPECT_FALSE(fs::exists(dir / "with" / "clothed_body.ply"));
}

}  // namespace
}  // namespace diffustereo
