#include "diffustereo/geometry/surface_sampling.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <vector>

#include "diffustereo/util/error.h"
#include "diffustereo/util/random.h"

namespace diffustereo {

MatrixX3dR SampleSurface(const TriangleMesh& mesh, int samples, uint64_t seed) {
  std::vector<double> cumulative(mesh.NumFaces());
  double total = 0;
  for (int f = 0; f < mesh.NumFaces(); ++f) {
    const Eigen::Vector3d a = mesh.vertices.row(mesh.faces(f, 0));
    const Eigen::Vector3d b = mesh.vertices.row(mesh.faces(f, 1));
    const Eigen::Vector3d c = mesh.vertices.row(mesh.faces(f, 2));
    total += 0.5 * (b - a).cross(c - a).norm();
    cumulative[f] = total;
  }
  DS_CHECK(total > 0);
  Random rng = Random::FromState(seed * 0x2545F4914F6CDD1Dull + 17);
  MatrixX3dR points(samples, 3);
  for (int s = 0; s < samples; ++s) {
    const double r = rng.Uniform() * total;
    const int f = static_cast<int>(
        std::upper_bound(cumulative.begin(), cumulative.end(), r) -
        cumulative.begin());
    const int face = std::min(f, mesh.NumFaces() - 1);
    const double u = rng.Uniform(), v = rng.Uniform();
    const double su = std::sqrt(u);
    const Eigen::Vector3d a = mesh.vertices.row(mesh.faces(face, 0));
    const Eigen::Vector3d b = mesh.vertices.row(mesh.faces(face, 1));
    const Eigen::Vector3d c = mesh.vertices.row(mesh.faces(face, 2));
    points.row(s) = ((1 - su) * a + su * (1 - v) * b + su * v * c).transpose();
  }
  return points;
}

}  // namespace diffustereo
