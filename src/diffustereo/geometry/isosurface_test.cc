#include "diffustereo/geometry/isosurface.h"

#include <gtest/gtest.h>

#include <map>

namespace diffustereo {
namespace {

ScalarGrid SphereGrid(double radius, double voxel) {
  ScalarGrid g;
  g.voxel_m = voxel;
  const int n = static_cast<int>(std::ceil(2.6 * radius / voxel)) + 1;
  g.nx = g.ny = g.nz = n;
  g.origin = Eigen::Vector3d::Constant(-1.3 * radius);
  g.values.resize(static_cast<size_t>(n) * n * n);
  for (int k = 0; k < n; ++k)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i)
        g.values[g.Index(i, j, k)] =
            static_cast<float>(radius - g.Node(i, j, k).norm());
  return g;
}

TEST(Isosurface, SphereIsClosedOutwardAndAccurate) {
  const TriangleMesh mesh = ExtractIsosurface(SphereGrid(0.5, 0.02));
  ASSERT_GT(mesh.NumFaces(), 1000);
  // Closed: every undirected edge in exactly two faces, each direction once.
  std::map<std::pair<int, int>, int> directed;
  for (int f = 0; f < mesh.NumFaces(); ++f)
    for (int k = 0; k < 3; ++k)
      ++directed[{mesh.faces(f, k), mesh.faces(f, (k + 1) % 3)}];
  for (const auto& [edge, count] : directed) {
    EXPECT_EQ(count, 1);
    EXPECT_EQ(directed.count({edge.second, edge.first}), 1u);
  }
  const double volume = SignedVolume(mesh);
  EXPECT_NEAR(volume, 4.0 / 3.0 * M_PI * 0.125, 0.02 * 0.52);
  // Vertices lie near the sphere (sub-voxel, linear interpolation).
  double worst = 0;
  for (int v = 0; v < mesh.NumVertices(); ++v)
    worst = std::max(worst, std::abs(mesh.vertices.row(v).norm() - 0.5));
  EXPECT_LT(worst, 0.25 * 0.02);
}

TEST(Isosurface, TaubinSmoothingKeepsVolume) {
  TriangleMesh mesh = ExtractIsosurface(SphereGrid(0.5, 0.03));
  const double before = SignedVolume(mesh);
  TaubinSmooth(&mesh, 10);
  EXPECT_NEAR(SignedVolume(mesh), before, 0.02 * before);
  double worst = 0;
  for (int v = 0; v < mesh.NumVertices(); ++v)
    worst = std::max(worst, std::abs(mesh.vertices.row(v).norm() - 0.5));
  EXPECT_LT(worst, 0.01);
}

}  // namespace
}  // namespace diffustereo
