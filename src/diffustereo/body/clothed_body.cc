#include "diffustereo/body/clothed_body.h"

#include <Eigen/Sparse>
#include <algorithm>

#include "diffustereo/geometry/point_grid.h"
#include "diffustereo/geometry/subdivision.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/threads.h"

namespace diffustereo {

void ClothedBodyOptions::Check() const {
  if (subdivisions < 0 || subdivisions > 3)
    Fail("clothed body: subdivisions must be within 0..3, got {}",
         subdivisions);
  if (!(search_m > 0 && min_offset_m <= 0 && max_offset_m >= 0 &&
        smoothness > 0))
    Fail("clothed body: search radius and smoothness must be positive");
}

ClothedBody MakeClothedBody(const TriangleMesh& body, const MatrixX3dR& points,
                            const MatrixX3dR& normals,
                            const ClothedBodyOptions& options) {
  options.Check();
  DS_CHECK(points.rows() == normals.rows());
  TriangleMesh plain;
  plain.vertices = body.vertices;
  plain.faces = body.faces;
  TriangleMesh mesh =
      LoopSubdivide(RemoveUnreferencedVertices(plain), options.subdivisions);
  mesh.ComputeVertexNormals();
  const int n = mesh.NumVertices();

  // Observed offsets: every point offsets its nearest compatible vertex.
  const PointGrid grid(mesh.vertices, options.search_m);
  std::vector<int> nearest(points.rows(), -1);
  ParallelFor(points.rows(), [&](int64_t i) {
    const Eigen::Vector3d p = points.row(i).transpose();
    nearest[i] = grid.Nearest(p, options.search_m, [&](int v) {
      return mesh.vertex_normals.row(v).dot(normals.row(i)) > 0.3;
    });
  });
  Eigen::VectorXd sum = Eigen::VectorXd::Zero(n), count = sum;
  for (int i = 0; i < points.rows(); ++i) {
    const int v = nearest[i];
    if (v < 0) continue;
    const double s =
        (points.row(i) - mesh.vertices.row(v)).dot(mesh.vertex_normals.row(v));
    sum[v] += std::clamp(s, options.min_offset_m, options.max_offset_m);
    count[v] += 1;
  }

  // Smooth offsets: min sum_v c_v (d_v - o_v)^2 + smoothness * sum_edges
  // (d_a - d_b)^2 + a tiny pull to 0 (parts without any data).
  std::vector<Eigen::Triplet<double>> triplets;
  Eigen::VectorXd rhs = Eigen::VectorXd::Zero(n);
  for (int v = 0; v < n; ++v) {
    const double c = std::min(count[v], 4.0);
    triplets.push_back({v, v, c + 1e-6});
    if (count[v] > 0) rhs[v] = c * sum[v] / count[v];
  }
  for (int f = 0; f < mesh.NumFaces(); ++f)
    for (int k = 0; k < 3; ++k) {
      // Each interior edge is seen from two faces: half weight each.
      const int a = mesh.faces(f, k), b = mesh.faces(f, (k + 1) % 3);
      const double w = 0.5 * options.smoothness;
      triplets.push_back({a, a, w});
      triplets.push_back({b, b, w});
      triplets.push_back({a, b, -w});
      triplets.push_back({b, a, -w});
    }
  Eigen::SparseMatrix<double> A(n, n);
  A.setFromTriplets(triplets.begin(), triplets.end());
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> solver(A);
  if (solver.info() != Eigen::Success)
    throw InternalError("clothed body: the offset system is singular");
  const Eigen::VectorXd d = solver.solve(rhs);

  ClothedBody out;
  out.observed.resize(n);
  for (int v = 0; v < n; ++v) {
    out.observed[v] = count[v] > 0;
    mesh.vertices.row(v) +=
        std::clamp(d[v], options.min_offset_m, options.max_offset_m) *
        mesh.vertex_normals.row(v);
  }
  mesh.ComputeVertexNormals();
  out.mesh = std::move(mesh);
  return out;
}

}  // namespace diffustereo
