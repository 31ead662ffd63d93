#include "diffustereo/geometry/manifold.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <set>

#include "diffustereo/geometry/isosurface.h"
#include "diffustereo/geometry/primitives.h"

namespace diffustereo {
namespace {

int64_t EulerCharacteristic(const TriangleMesh& mesh) {
  std::set<std::pair<int, int>> edges;
  for (int f = 0; f < mesh.NumFaces(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int a = mesh.faces(f, k), b = mesh.faces(f, (k + 1) % 3);
      edges.insert({std::min(a, b), std::max(a, b)});
    }
  return mesh.NumVertices() - static_cast<int64_t>(edges.size()) +
         mesh.NumFaces();
}

// Two blocks of inside nodes that meet only along a grid edge: the
// isosurface's sheets touch there (edges of four faces).
ScalarGrid TouchingBlocks() {
  ScalarGrid g;
  g.nx = g.ny = g.nz = 10;
  g.voxel_m = 0.01;
  g.values.assign(1000, -1.0f);
  for (int k = 2; k < 8; ++k)
    for (int j = 1; j < 9; ++j)
      for (int i = 1; i < 9; ++i) {
        const bool low = i < 5 && j < 5, high = i >= 5 && j >= 5;
        if ((low && i >= 2 && j >= 2) || (high && i <= 7 && j <= 7))
          g.values[g.Index(i, j, k)] = 1.0f;
      }
  return g;
}

TEST(Manifold, TouchingSheetsAreSplitWithoutHoles) {
  TriangleMesh mesh = ExtractIsosurface(TouchingBlocks());
  const MeshTopology before = AnalyzeTopology(mesh);
  ASSERT_GT(before.nonmanifold_edges + before.nonmanifold_vertices, 0);
  ASSERT_EQ(before.boundary_edges, 0);
  const double volume = SignedVolume(mesh);
  const ManifoldRepairStats stats = RepairManifold(&mesh);
  EXPECT_GT(stats.split_vertices, 0);
  const MeshTopology after = AnalyzeTopology(mesh);
  EXPECT_TRUE(after.IsClosedManifold())
      << after.boundary_edges << " boundary, " << after.nonmanifold_edges
      << " non-manifold edges, " << after.nonmanifold_vertices
      << " non-manifold vertices, " << after.degenerate_faces << " degenerate";
  // Two separate closed surfaces of genus 0: chi = 2 + 2.
  EXPECT_EQ(EulerCharacteristic(mesh), 4);
  // Surface nets' faces cross where the blocks meet; they are smoothed
  // apart. Blocks 3 voxels wide lose 10.1 % of their volume to that
  // (measured); more than 12 % would be a regression.
  EXPECT_GT(before.self_intersections, 0);
  EXPECT_EQ(after.self_intersections, 0);
  EXPECT_GT(stats.smoothed_vertices, 0);
  const double repaired = SignedVolume(mesh);
  EXPECT_LT(repaired, volume);
  EXPECT_GT(repaired, 0.88 * volume);
}

TEST(Manifold, CoincidentCornersAreCollapsed) {
  TriangleMesh mesh = MakeIcosphere(2, 1.0, Eigen::Vector3d::Zero());
  ASSERT_TRUE(AnalyzeTopology(mesh).IsClosedManifold());
  // Move one end of an edge onto the other: its two faces lose their area.
  const int a = mesh.faces(7, 0), b = mesh.faces(7, 1);
  mesh.vertices.row(b) = mesh.vertices.row(a);
  EXPECT_EQ(AnalyzeTopology(mesh).degenerate_faces, 2);
  const int vertices = mesh.NumVertices();
  const ManifoldRepairStats stats = RepairManifold(&mesh);
  EXPECT_EQ(stats.collapsed_edges, 1);
  EXPECT_EQ(mesh.NumVertices(), vertices - 1);
  EXPECT_TRUE(AnalyzeTopology(mesh).IsClosedManifold());
  EXPECT_EQ(EulerCharacteristic(mesh), 2);
}

TEST(Manifold, CollinearCornersAreFlipped) {
  TriangleMesh mesh = MakeIcosphere(2, 1.0, Eigen::Vector3d::Zero());
  // Put a corner on the midpoint of the opposite edge (a cap).
  const int a = mesh.faces(11, 0), b = mesh.faces(11, 1), c = mesh.faces(11, 2);
  mesh.vertices.row(c) = 0.5 * (mesh.vertices.row(a) + mesh.vertices.row(b));
  EXPECT_GE(AnalyzeTopology(mesh).degenerate_faces, 1);
  const int faces = mesh.NumFaces();
  const ManifoldRepairStats stats = RepairManifold(&mesh);
  EXPECT_GE(stats.flipped_edges, 1);
  EXPECT_EQ(mesh.NumFaces(), faces);
  EXPECT_TRUE(AnalyzeTopology(mesh).IsClosedManifold());
  EXPECT_EQ(EulerCharacteristic(mesh), 2);
}

TEST(Manifold, AClosedManifoldIsLeftAsItIs) {
  TriangleMesh mesh = MakeIcosphere(3, 0.5, Eigen::Vector3d(1, 2, 3));
  mesh.vertex_colors = MatrixX3dR::Constant(mesh.NumVertices(), 3, 0.25);
  const TriangleMesh copy = mesh;
  const ManifoldRepairStats stats = RepairManifold(&mesh);
  EXPECT_EQ(stats.split_vertices + stats.collapsed_edges + stats.flipped_edges +
                stats.dropped_faces,
            0);
  EXPECT_EQ(mesh.faces, copy.faces);
  EXPECT_EQ(mesh.vertices, copy.vertices);
  EXPECT_EQ(mesh.vertex_colors, copy.vertex_colors);
}

TEST(Manifold, HolesAreReportedAndClosed) {
  TriangleMesh mesh = MakeIcosphere(2, 1.0, Eigen::Vector3d::Zero());
  // Remove two neighbouring faces: a four-edge hole.
  std::vector<int> keep;
  const int a = mesh.faces(0, 0), b = mesh.faces(0, 1);
  for (int f = 0; f < mesh.NumFaces(); ++f) {
    int shared = 0;
    for (int k = 0; k < 3; ++k)
      shared += mesh.faces(f, k) == a || mesh.faces(f, k) == b;
    if (shared < 2) keep.push_back(f);
  }
  ASSERT_EQ(keep.size(), static_cast<size_t>(mesh.NumFaces() - 2));
  MatrixX3iR faces(keep.size(), 3);
  for (size_t i = 0; i < keep.size(); ++i)
    faces.row(i) = mesh.faces.row(keep[i]);
  mesh.faces = faces;
  const MeshTopology t = AnalyzeTopology(mesh);
  EXPECT_EQ(t.boundary_edges, 4);
  EXPECT_FALSE(t.IsClosedManifold());
  const ManifoldRepairStats stats = RepairManifold(&mesh);
  EXPECT_EQ(stats.filled_holes, 1);
  EXPECT_TRUE(AnalyzeTopology(mesh).IsClosedManifold());
  EXPECT_EQ(EulerCharacteristic(mesh), 2);
  EXPECT_GT(SignedVolume(mesh), 0.95 * 4.0 / 3.0 * M_PI);
}

// Appends triangle (a, b, c) with its own three vertices.
void AddTriangle(TriangleMesh* mesh, const Eigen::Vector3d& a,
                 const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  const int v = mesh->NumVertices();
  mesh->vertices.conservativeResize(v + 3, 3);
  mesh->vertices.row(v) = a.transpose();
  mesh->vertices.row(v + 1) = b.transpose();
  mesh->vertices.row(v + 2) = c.transpose();
  const int f = mesh->NumFaces();
  mesh->faces.conservativeResize(f + 1, 3);
  mesh->faces.row(f) << v, v + 1, v + 2;
}

Eigen::Vector3d Centroid(const TriangleMesh& mesh, int f) {
  return (mesh.vertices.row(mesh.faces(f, 0)) +
          mesh.vertices.row(mesh.faces(f, 1)) +
          mesh.vertices.row(mesh.faces(f, 2)))
             .transpose() /
         3.0;
}

TEST(Manifold, EachCrossingPairIsCountedOnce) {
  // Thin needles through the centres of 32 faces of a sphere, each long
  // enough to span several hash cells and too thin to reach a neighbour
  // face: exactly 32 crossing pairs.
  TriangleMesh mesh = MakeIcosphere(3, 0.5, Eigen::Vector3d(0.1, 1, -0.2));
  const int sphere_faces = mesh.NumFaces();
  const double edge = (mesh.vertices.row(mesh.faces(0, 0)) -
                       mesh.vertices.row(mesh.faces(0, 1)))
                          .norm();
  ASSERT_EQ(AnalyzeTopology(mesh).self_intersections, 0);
  for (int k = 0; k < 32; ++k) {
    const int f = 37 * k + 5;
    ASSERT_LT(f, sphere_faces);
    const Eigen::Vector3d c = Centroid(mesh, f);
    const Eigen::Vector3d n = (c - Eigen::Vector3d(0.1, 1, -0.2)).normalized();
    const Eigen::Vector3d t = n.unitOrthogonal();
    const double below = (0.5 + 0.7 * (k % 5)) * edge;  // up to 3.3 edges
    AddTriangle(&mesh, c - below * n, c + 0.4 * edge * n,
                c - below * n + 0.03 * edge * t);
  }
  EXPECT_EQ(AnalyzeTopology(mesh).self_intersections, 32);
}

TEST(Manifold, ComponentsWithNothingInsideAreDropped) {
  // Two back-to-back faces crossing a sphere (what a tiny Poisson blob
  // pressed onto the hull becomes): no collapse, flip or smoothing mends
  // them, and they enclose nothing.
  TriangleMesh mesh = MakeIcosphere(3, 0.5, Eigen::Vector3d::Zero());
  const TriangleMesh sphere = mesh;
  const Eigen::Vector3d a(0.45, -0.05, 0), b(0.55, -0.05, 0), c(0.5, 0.05, 0);
  AddTriangle(&mesh, a, b, c);
  const int v = mesh.NumVertices() - 3, f = mesh.NumFaces();
  mesh.faces.conservativeResize(f + 1, 3);
  mesh.faces.row(f) << v, v + 2, v + 1;
  const MeshTopology before = AnalyzeTopology(mesh);
  EXPECT_GT(before.self_intersections, 0);
  const ManifoldRepairStats stats = RepairManifold(&mesh);
  EXPECT_EQ(stats.dropped_faces, 2);
  EXPECT_TRUE(AnalyzeTopology(mesh).IsWatertight());
  // The sphere is untouched (its vertices renumbered).
  EXPECT_EQ(mesh.NumFaces(), sphere.NumFaces());
  EXPECT_EQ(mesh.NumVertices(), sphere.NumVertices());
  EXPECT_DOUBLE_EQ(SignedVolume(mesh), SignedVolume(sphere));
}

}  // namespace
}  // namespace diffustereo
