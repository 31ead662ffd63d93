#include "diffustereo/geometry/winding_number.h"

#include <gtest/gtest.h>

#include "diffustereo/geometry/primitives.h"

namespace diffustereo {
namespace {

TEST(WindingNumber, CountsTheShellsAroundAPoint) {
  // Two concentric spheres: 2 inside both, 1 between them, 0 outside, and
  // about 1/2 at a vertex of the outer one.
  TriangleMesh mesh = MakeIcosphere(3, 1.0, Eigen::Vector3d(0.2, 1, 0));
  const TriangleMesh inner = MakeIcosphere(3, 0.5, Eigen::Vector3d(0.2, 1, 0));
  const int nv = mesh.NumVertices(), nf = mesh.NumFaces();
  mesh.vertices.conservativeResize(nv + inner.NumVertices(), 3);
  mesh.vertices.bottomRows(inner.NumVertices()) = inner.vertices;
  mesh.faces.conservativeResize(nf + inner.NumFaces(), 3);
  mesh.faces.bottomRows(inner.NumFaces()) = inner.faces.array() + nv;
  MatrixX3dR points(4, 3);
  points << 0.2, 1.1, 0.05,  // inside both
      0.2, 1.75, 0,          // between the shells
      2.0, 1, 0,             // outside
      0, 0, 0;
  points.row(3) = mesh.vertices.row(7);  // on the outer shell
  const Eigen::VectorXd w = WindingNumbers(mesh, points);
  EXPECT_NEAR(w[0], 2.0, 1e-9);
  EXPECT_NEAR(w[1], 1.0, 1e-9);
  EXPECT_NEAR(w[2], 0.0, 1e-9);
  // At a vertex its own faces add nothing and the others bend away from
  // the tangent plane: less than a half, measured 0.460.
  EXPECT_NEAR(w[3], 0.46, 0.01);
}

TEST(WindingNumber, FlipsSignWithTheOrientation) {
  TriangleMesh mesh = MakeIcosphere(2, 1.0, Eigen::Vector3d::Zero());
  mesh.faces.col(1).swap(mesh.faces.col(2));
  MatrixX3dR points(1, 3);
  points << 0.1, -0.2, 0.3;
  EXPECT_NEAR(WindingNumbers(mesh, points)[0], -1.0, 1e-9);
}

}  // namespace
}  // namespace diffustereo
