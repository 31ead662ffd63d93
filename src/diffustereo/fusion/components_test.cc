#include "diffustereo/fusion/components.h"

#include <gtest/gtest.h>

#include "diffustereo/geometry/primitives.h"

namespace diffustereo {
namespace {

// `parts` as one mesh; an inverted part has its faces flipped (a void).
TriangleMesh Union(const std::vector<std::pair<TriangleMesh, bool>>& parts) {
  TriangleMesh out;
  for (const auto& [part, inverted] : parts) {
    const int base = out.NumVertices(), faces = out.NumFaces();
    out.vertices.conservativeResize(base + part.NumVertices(), 3);
    out.vertices.bottomRows(part.NumVertices()) = part.vertices;
    out.faces.conservativeResize(faces + part.NumFaces(), 3);
    for (int f = 0; f < part.NumFaces(); ++f) {
      Eigen::RowVector3i tri = part.faces.row(f).array() + base;
      if (inverted) std::swap(tri(1), tri(2));
      out.faces.row(faces + f) = tri;
    }
  }
  return out;
}

TEST(Components, LabelsCountConnectedParts) {
  const TriangleMesh a = MakeIcosphere(2, 0.1, {0, 0, 0});
  const TriangleMesh mesh =
      Union({{a, false}, {MakeIcosphere(1, 0.1, {1, 0, 0}), false}});
  int count = 0;
  const std::vector<int> label = ComponentLabels(mesh, &count);
  EXPECT_EQ(count, 2);
  EXPECT_EQ(label[0], label[a.NumVertices() - 1]);
  EXPECT_NE(label[0], label[a.NumVertices()]);
}

TEST(Components, HiddenAndStrayShellsGoTheRestStays) {
  const Eigen::Vector3d c(0, 1, 0);
  const TriangleMesh body = MakeIcosphere(4, 0.3, c);
  const TriangleMesh void_shell = MakeIcosphere(2, 0.1, c);  // inverted
  const TriangleMesh inner =
      MakeIcosphere(2, 0.05, c + Eigen::Vector3d(0.1, 0, 0));
  const TriangleMesh stray =
      MakeIcosphere(2, 0.03, c + Eigen::Vector3d(0.9, 0, 0));
  // 1 cm outside the body: a detached part of the subject (a finger).
  const TriangleMesh near =
      MakeIcosphere(2, 0.03, c + Eigen::Vector3d(0, 0, 0.34));
  // Another subject, more than 5 % of the largest's area.
  const TriangleMesh other =
      MakeIcosphere(3, 0.2, c + Eigen::Vector3d(-1.5, 0, 0));
  const TriangleMesh mesh = Union({{body, false},
                                   {void_shell, true},
                                   {inner, false},
                                   {stray, false},
                                   {near, false},
                                   {other, false}});
  HiddenComponentStats stats;
  const TriangleMesh kept =
      RemoveHiddenAndStrayComponents(mesh, 0.05, 0.02, &stats);
  EXPECT_EQ(stats.voids, 1);
  EXPECT_EQ(stats.enclosed, 1);
  EXPECT_EQ(stats.strays, 1);
  EXPECT_EQ(kept.NumFaces(),
            body.NumFaces() + near.NumFaces() + other.NumFaces());
  const double removed =
      void_shell.SurfaceArea() + inner.SurfaceArea() + stray.SurfaceArea();
  EXPECT_NEAR(stats.removed_area_m2, removed, 1e-9);
  // A stray distance beyond its gap keeps the stray shell too.
  EXPECT_EQ(RemoveHiddenAndStrayComponents(mesh, 0.05, 0.7).NumFaces(),
            kept.NumFaces() + stray.NumFaces());
}

TEST(Components, OneComponentIsReturnedAsIs) {
  const TriangleMesh body = MakeIcosphere(2, 0.3, {0, 1, 0});
  HiddenComponentStats stats;
  EXPECT_EQ(RemoveHiddenAndStrayComponents(body, 0.05, 0.02, &stats).NumFaces(),
            body.NumFaces());
  EXPECT_EQ(stats.voids + stats.enclosed + stats.strays, 0);
}

}  // namespace
}  // namespace diffustereo
