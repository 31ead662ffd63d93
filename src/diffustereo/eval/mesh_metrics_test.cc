#include "diffustereo/eval/mesh_metrics.h"
#include "diffustereo/geometry/surface_sampling.h"

#include <gtest/gtest.h>

#include "diffustereo/geometry/primitives.h"
#include "diffustereo/util/error.h"

namespace diffustereo {
namespace {

TEST(MeshMetrics, EdgeCountsFindHolesAndNonManifoldEdges) {
  TriangleMesh sphere = MakeIcosphere(2, 1.0, Eigen::Vector3d::Zero());
  const EdgeCounts closed = CountEdges(sphere);
  EXPECT_EQ(closed.boundary, 0);
  EXPECT_EQ(closed.non_manifold, 0);
  EXPECT_EQ(closed.edges, 3 * sphere.NumFaces() / 2);
  // A hole: drop one face, its 3 edges bound one face each.
  TriangleMesh holed = sphere;
  holed.faces.conservativeResize(sphere.NumFaces() - 1, 3);
  EXPECT_EQ(CountEdges(holed).boundary, 3);
  // Two copies sharing their vertices: every edge bounds 4 faces.
  TriangleMesh doubled = sphere;
  doubled.faces.conservativeResize(2 * sphere.NumFaces(), 3);
  doubled.faces.bottomRows(sphere.NumFaces()) = sphere.faces;
  EXPECT_EQ(CountEdges(doubled).non_manifold, closed.edges);
}

TEST(MeshMetrics, SamplesAreUniformOnTheSurface) {
  const TriangleMesh sphere = MakeIcosphere(4, 1.0, {0, 0, 0});
  const MatrixX3dR points = SampleSurface(sphere, 20000, 3);
  // On the sphere (up to tessellation) and balanced between hemispheres.
  int upper = 0;
  for (int i = 0; i < points.rows(); ++i) {
    EXPECT_NEAR(points.row(i).norm(), 1.0, 2e-3);
    upper += points(i, 1) > 0;
  }
  EXPECT_NEAR(upper / 20000.0, 0.5, 0.02);
  // Seeded: the same seed gives the same points.
  EXPECT_EQ((SampleSurface(sphere, 100, 3) - points.topRows(100)).norm(), 0.0);
}

TEST(MeshMetrics, ConcentricSpheresHaveKnownDistances) {
  const TriangleMesh gt = MakeIcosphere(6, 1.0, {0, 0, 0});
  const TriangleMesh pred = MakeIcosphere(6, 1.003, {0, 0, 0});  // 3 mm out
  MeshEvalOptions options;
  options.samples = 100000;
  const MeshMetrics m = EvaluateMesh(pred, gt, options);
  // Tessellation of a unit sphere at level 6 deviates by < 0.1 mm.
  EXPECT_NEAR(m.p2s_mm, 3.0, 0.15);
  EXPECT_NEAR(m.s2p_mm, 3.0, 0.15);
  EXPECT_NEAR(m.chamfer_mm, 3.0, 0.15);
  EXPECT_NEAR(m.within_1mm, 0.0, 1e-9);
  EXPECT_NEAR(m.within_2mm, 0.0, 1e-9);
  EXPECT_NEAR(m.within_5mm, 100.0, 1e-9);
  const MeshMetrics same = EvaluateMesh(gt, gt, options);
  EXPECT_LT(same.chamfer_mm, 1e-6);
  EXPECT_NEAR(same.within_1mm, 100.0, 1e-9);
}

TEST(MeshMetrics, ErrorColoursFollowTheRamp) {
  const TriangleMesh gt = MakeIcosphere(4, 1.0, {0, 0, 0});
  auto colour_at = [&](double radius) {
    const TriangleMesh c =
        ColorByError(MakeIcosphere(4, radius, {0, 0, 0}), gt);
    EXPECT_EQ(c.vertex_colors.rows(), c.vertices.rows());
    return Eigen::Vector3d(c.vertex_colors.row(0).transpose());
  };
  // Vertices of the same tessellation lie exactly on each other's sphere.
  EXPECT_LT((colour_at(1.0) - Eigen::Vector3d(0.1, 0.8, 0.2)).norm(), 1e-6);
  EXPECT_LT((colour_at(1.005) - Eigen::Vector3d(1.0, 0.9, 0.1)).norm(), 1e-3);
  EXPECT_LT((colour_at(1.02) - Eigen::Vector3d(0.9, 0.1, 0.1)).norm(), 1e-3);
  EXPECT_LT((colour_at(1.1) - Eigen::Vector3d(0.9, 0.1, 0.9)).norm(), 1e-6);
  // Half-way between yellow and red at 12.5 mm.
  EXPECT_LT((colour_at(1.0125) - Eigen::Vector3d(0.95, 0.5, 0.1)).norm(), 1e-3);
}

TEST(MeshMetrics, ChamferSeesMissingParts) {
  // A hemisphere-only prediction: P2S small, the GT->pred side large.
  const TriangleMesh gt = MakeIcosphere(5, 1.0, {0, 0, 0});
  TriangleMesh half = gt;
  int kept = 0;
  for (int f = 0; f < gt.NumFaces(); ++f)
    if (gt.vertices(gt.faces(f, 0), 1) > 0)
      half.faces.row(kept++) = gt.faces.row(f);
  half.faces.conservativeResize(kept, 3);
  MeshEvalOptions options;
  options.samples = 20000;
  const MeshMetrics m = EvaluateMesh(half, gt, options);
  EXPECT_LT(m.p2s_mm, 1e-6);
  EXPECT_GT(m.s2p_mm, 100.0);
  EXPECT_EQ(m.beyond_20mm, 0.0);
}

TEST(MeshMetrics, BeyondTwentyMillimetresIsTheFarAreaShare) {
  // A sphere plus a second one 10 cm away of a quarter of its area: 20 %
  // of the prediction's area is phantom.
  const TriangleMesh gt = MakeIcosphere(5, 0.2, {0, 0, 0});
  TriangleMesh pred = gt;
  const TriangleMesh far = MakeIcosphere(5, 0.1, {0.5, 0, 0});
  const int nv = pred.NumVertices(), nf = pred.NumFaces();
  pred.vertices.conservativeResize(nv + far.NumVertices(), 3);
  pred.vertices.bottomRows(far.NumVertices()) = far.vertices;
  pred.faces.conservativeResize(nf + far.NumFaces(), 3);
  pred.faces.bottomRows(far.NumFaces()) = far.faces.array() + nv;
  MeshEvalOptions options;
  options.samples = 40000;
  const MeshMetrics m = EvaluateMesh(pred, gt, options);
  EXPECT_NEAR(m.beyond_20mm, 20.0, 1.0);
}

TEST(MeshMetrics, EmptyMeshIsRefused) {
  EXPECT_THROW(EvaluateMesh(TriangleMesh{}, MakeIcosphere(1, 1, {0, 0, 0})),
               Error);
}

}  // namespace
}  // namespace diffustereo
