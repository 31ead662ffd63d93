#include "diffustereo/geometry/mesh.h"

#include <gtest/gtest.h>

#include "diffustereo/geometry/primitives.h"
#include "diffustereo/util/error.h"

namespace diffustereo {
namespace {

TEST(Mesh, IcosphereAreaAndNormals) {
  const TriangleMesh sphere = MakeIcosphere(5, 2.0, {1, 0, 0});
  EXPECT_EQ(sphere.NumFaces(), 20 * 1024);
  EXPECT_NEAR(sphere.SurfaceArea(), 4 * M_PI * 4.0, 4 * M_PI * 4.0 * 2e-3);
  const MatrixX3dR normals = sphere.FaceNormals();
  for (int f = 0; f < sphere.NumFaces(); f += 97) {
    const Eigen::Vector3d centroid = (sphere.vertices.row(sphere.faces(f, 0)) +
                                      sphere.vertices.row(sphere.faces(f, 1)) +
                                      sphere.vertices.row(sphere.faces(f, 2))) /
                                     3.0;
    const Eigen::Vector3d outward =
        (centroid - Eigen::Vector3d(1, 0, 0)).normalized();
    EXPECT_GT(normals.row(f).dot(outward), 0.999);
  }
}

TEST(Mesh, RemoveUnreferencedVerticesKeepsGeometry) {
  TriangleMesh mesh = MakeRectangle({0, 0, 0}, {1, 0, 0}, {0, 1, 0}, 1, 1);
  mesh.vertices.conservativeResize(6, 3);
  mesh.vertices.row(4) << 9, 9, 9;
  mesh.vertices.row(5) << 8, 8, 8;
  mesh.vertex_colors = MatrixX3dR::Constant(6, 3, 0.5);
  std::vector<int> old_from_new;
  const TriangleMesh compact = RemoveUnreferencedVertices(mesh, &old_from_new);
  EXPECT_EQ(compact.NumVertices(), 4);
  EXPECT_EQ(compact.vertex_colors.rows(), 4);
  EXPECT_NEAR(compact.SurfaceArea(), 4.0, 1e-12);
  EXPECT_EQ(old_from_new.size(), 4u);
  EXPECT_NEAR(compact.MaxCorner().maxCoeff(), 1.0, 1e-12);
}

TEST(Mesh, CheckRejectsBadIndicesAndNaN) {
  TriangleMesh mesh = MakeRectangle({0, 0, 0}, {1, 0, 0}, {0, 1, 0}, 1, 1);
  EXPECT_NO_THROW(mesh.Check("m"));
  TriangleMesh bad = mesh;
  bad.faces(1, 2) = 7;
  EXPECT_THROW(bad.Check("m"), Error);
  bad = mesh;
  bad.vertices(2, 1) = std::numeric_limits<double>::infinity();
  EXPECT_THROW(bad.Check("m"), Error);
}

}  // namespace
}  // namespace diffustereo
