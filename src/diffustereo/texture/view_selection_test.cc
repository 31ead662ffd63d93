#include "diffustereo/texture/view_selection.h"

#include <gtest/gtest.h>

#include <random>

#include "diffustereo/geometry/primitives.h"

namespace diffustereo {
namespace {

TEST(FaceAdjacency, ClosedSphereHasThreeNeighboursPerFace) {
  const TriangleMesh sphere = MakeIcosphere(2, 1.0, Eigen::Vector3d::Zero());
  const FaceAdjacency adjacency = ComputeFaceAdjacency(sphere);
  for (int f = 0; f < sphere.NumFaces(); ++f) EXPECT_EQ(adjacency.Degree(f), 3);
}

TEST(SelectViews, PottsLowersTheEnergyOfNoisyQualities) {
  // Two views with noisy, nearly equal qualities: the greedy choice is a
  // patchwork, the MRF finds large charts at a lower energy.
  const TriangleMesh sphere = MakeIcosphere(3, 1.0, Eigen::Vector3d::Zero());
  const FaceAdjacency adjacency = ComputeFaceAdjacency(sphere);
  const int nf = sphere.NumFaces(), nv = 2;
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> noise(0.8f, 1.2f);
  std::vector<float> quality(nf * nv);
  for (float& q : quality) q = noise(rng);
  quality[7 * nv + 1] = 0;  // face 7: only view 0 sees it
  ViewSelectionOptions options;
  ViewSelectionOptions greedy = options;
  greedy.bp_iterations = greedy.icm_sweeps = 0;
  const std::vector<int> a = SelectViews(quality, nv, adjacency, greedy);
  const std::vector<int> b = SelectViews(quality, nv, adjacency, options);
  const double ea = LabelingEnergy(quality, nv, adjacency, a, 0.5);
  const double eb = LabelingEnergy(quality, nv, adjacency, b, 0.5);
  EXPECT_LT(eb, 0.5 * ea);
  EXPECT_EQ(b[7], 0);
  int cut = 0;
  for (int f = 0; f < nf; ++f)
    for (int j = adjacency.start[f]; j < adjacency.start[f + 1]; ++j)
      cut += b[f] != b[adjacency.neighbors[j]];
  EXPECT_LT(cut / 2, nf / 10);
}

TEST(SelectViews, UnseenFacesAreUnlabelled) {
  const TriangleMesh sphere = MakeIcosphere(1, 1.0, Eigen::Vector3d::Zero());
  const FaceAdjacency adjacency = ComputeFaceAdjacency(sphere);
  std::vector<float> quality(sphere.NumFaces() * 3, 1.f);
  for (int v = 0; v < 3; ++v) quality[5 * 3 + v] = 0;
  const std::vector<int> labels = SelectViews(quality, 3, adjacency, {});
  EXPECT_EQ(labels[5], -1);
  for (int f = 0; f < sphere.NumFaces(); ++f)
    if (f != 5) EXPECT_GE(labels[f], 0);
}

}  // namespace
}  // namespace diffustereo
