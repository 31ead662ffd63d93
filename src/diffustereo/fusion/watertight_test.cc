// What users' tools say of our meshes: Open3D's own manifold and watertight
// tests (the ones behind `is_watertight()` in its Python API).
#include <gtest/gtest.h>
#include <open3d/geometry/TriangleMesh.h>

#include "diffustereo/fusion/fusion.h"
#include "diffustereo/geometry/isosurface.h"
#include "diffustereo/geometry/manifold.h"
#include "diffustereo/geometry/primitives.h"
#include "diffustereo/render/ray_caster.h"

namespace diffustereo {
namespace {

open3d::geometry::TriangleMesh ToOpen3d(const TriangleMesh& mesh) {
  open3d::geometry::TriangleMesh out;
  for (int v = 0; v < mesh.NumVertices(); ++v)
    out.vertices_.push_back(mesh.vertices.row(v).transpose());
  for (int f = 0; f < mesh.NumFaces(); ++f)
    out.triangles_.push_back(mesh.faces.row(f).transpose());
  return out;
}

// Two blocks that meet along one grid edge and at one corner.
ScalarGrid TouchingBlocks() {
  ScalarGrid g;
  g.nx = g.ny = g.nz = 12;
  g.voxel_m = 0.01;
  g.values.assign(12 * 12 * 12, -1.0f);
  auto block = [&](int i0, int j0, int k0, int i1, int j1, int k1) {
    for (int k = k0; k <= k1; ++k)
      for (int j = j0; j <= j1; ++j)
        for (int i = i0; i <= i1; ++i) g.values[g.Index(i, j, k)] = 1.0f;
  };
  block(2, 2, 2, 4, 4, 8);  // shares the edge x = 4..5, y = 4..5 below
  block(5, 5, 2, 7, 7, 8);
  block(8, 8, 9, 9, 9, 10);  // touches the second block at one corner
  return g;
}

TEST(Watertight, RepairedTouchingSheetsPassOpen3d) {
  TriangleMesh mesh = ExtractIsosurface(TouchingBlocks());
  ASSERT_FALSE(ToOpen3d(mesh).IsEdgeManifold(false) &&
               ToOpen3d(mesh).IsVertexManifold());
  RepairManifold(&mesh);
  const open3d::geometry::TriangleMesh o3d = ToOpen3d(mesh);
  EXPECT_TRUE(o3d.IsEdgeManifold(false));
  EXPECT_TRUE(o3d.IsVertexManifold());
  EXPECT_FALSE(o3d.IsSelfIntersecting());
  EXPECT_TRUE(o3d.IsWatertight());
  EXPECT_TRUE(o3d.IsOrientable());
}

TEST(Watertight, WellComposedGridGivesAManifoldDirectly) {
  ScalarGrid grid = TouchingBlocks();
  EXPECT_GT(MakeWellComposed(&grid), 0);
  EXPECT_EQ(MakeWellComposed(&grid), 0);  // nothing left to fill
  const open3d::geometry::TriangleMesh o3d = ToOpen3d(ExtractIsosurface(grid));
  EXPECT_TRUE(o3d.IsWatertight());
}

TEST(Watertight, FusedMeshPassesOpen3d) {
  // Two spheres a hair apart: Poisson's marching cubes meets both sheets in
  // the cells between them.
  RayCaster caster;
  caster.AddSphere({-0.1502, 1, 0}, 0.15);
  caster.AddSphere({0.1502, 1, 0}, 0.15);
  caster.Commit();
  RingRigOptions ring;
  ring.num_cameras = 8;
  ring.width = ring.height = 128;
  ring.target = {0, 1, 0};
  ring.height_m = 1.6;
  ring.radius_m = 2.0;
  ring.fov_deg = 30;
  const std::vector<Camera> cameras = MakeRingRig(ring).cameras;
  std::vector<cv::Mat> depths;
  RenderOptions render;
  render.normals = render.ids = false;
  for (const Camera& c : cameras)
    depths.push_back(caster.Render(c, render).depth_m);
  TriangleMesh coarse = MakeIcosphere(4, 0.15, {-0.1502, 1, 0});
  FuseOptions options;
  options.poisson_depth = 6;
  const TriangleMesh fused =
      FuseViews(cameras, depths, {}, {}, coarse, options, {});
  EXPECT_TRUE(AnalyzeTopology(fused).IsClosedManifold());
  const open3d::geometry::TriangleMesh o3d = ToOpen3d(fused);
  EXPECT_TRUE(o3d.IsEdgeManifold(false));
  EXPECT_TRUE(o3d.IsVertexManifold());
  EXPECT_FALSE(o3d.IsSelfIntersecting());
  EXPECT_TRUE(o3d.IsWatertight());
}

}  // namespace
}  // namespace diffustereo
