#include "diffustereo/geometry/winding_number.h"

#include <Eigen/Geometry>
#include <cmath>

#include "diffustereo/util/threads.h"

namespace diffustereo {

Eigen::VectorXd WindingNumbers(const TriangleMesh& mesh,
                               const MatrixX3dR& points, int num_threads) {
  Eigen::VectorXd w = Eigen::VectorXd::Zero(points.rows());
  ParallelFor(
      points.rows(),
      [&](int64_t i) {
        const Eigen::Vector3d p = points.row(i).transpose();
        double sum = 0;
        for (int f = 0; f < mesh.NumFaces(); ++f) {
          const Eigen::Vector3d a =
              mesh.vertices.row(mesh.faces(f, 0)).transpose() - p;
          const Eigen::Vector3d b =
              mesh.vertices.row(mesh.faces(f, 1)).transpose() - p;
          const Eigen::Vector3d c =
              mesh.vertices.row(mesh.faces(f, 2)).transpose() - p;
          const double la = a.norm(), lb = b.norm(), lc = c.norm();
          // Van Oosterom and Strackee's solid angle of a triangle:
          // tan(omega/2).
          const double det = a.dot(b.cross(c));
          const double den =
              la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
          sum += 2 * std::atan2(det, den);
        }
        w[i] = sum / (4 * M_PI);
      },
      num_threads);
  return w;
}

}  // namespace diffustereo
