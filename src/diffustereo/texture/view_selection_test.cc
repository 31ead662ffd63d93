#include "diffustereo/texture/view_selection.h"

#include <gtest/gtest.h>

#include <cmath>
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

TEST(ComputeFaceViewQuality, RelaxedViewsOnlyPaintFacesNoViewSeesStrictly) {
  // Two views from the same camera: view 0 without a mask (strict where
  // visible), view 1 with a mask of 1 px stripes that the 2 px erosion
  // empties (never strict, relaxed where a centroid lies on a stripe).
  const TriangleMesh sphere = MakeIcosphere(3, 0.3, Eigen::Vector3d::Zero());
  const double focal = 128 / std::tan(15 * M_PI / 180);
  const Camera cam =
      LookAtCamera("cam", 256, 256, focal, Eigen::Vector3d(0, 0, 1.5),
                   Eigen::Vector3d::Zero());
  std::vector<TextureView> views(2);
  for (TextureView& view : views) {
    view.camera = cam;
    view.image = cv::Mat(256, 256, CV_8UC3, cv::Scalar::all(128));
  }
  views[1].mask = cv::Mat(256, 256, CV_8U, cv::Scalar(0));
  for (int x = 0; x < 256; x += 2) views[1].mask.col(x).setTo(255);
  ViewSelectionOptions options;
  options.num_threads = 1;
  const std::vector<float> both =
      ComputeFaceViewQuality(views, sphere, options);
  const std::vector<float> relaxed_only =
      ComputeFaceViewQuality({views[1]}, sphere, options);
  // Same camera, same face: where both views are relaxed (view 0 fails a
  // depth test near the silhouette) their qualities are equal; where view 0
  // is strict, view 1's relaxed quality (which it has alone) is dropped.
  int dropped = 0;
  for (int f = 0; f < sphere.NumFaces(); ++f) {
    if (both[f * 2] > 0 && both[f * 2 + 1] > 0)
      EXPECT_FLOAT_EQ(both[f * 2], both[f * 2 + 1]) << "face " << f;
    dropped += both[f * 2] > 0 && both[f * 2 + 1] == 0 && relaxed_only[f] > 0;
  }
  EXPECT_GT(dropped, 0);
}

}  // namespace
}  // namespace diffustereo
