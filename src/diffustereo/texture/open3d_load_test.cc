// The written OBJ and GLB load with their texture in Open3D (its C++ API,
// the same readers as its Python one): no Blender needed to check them.
#include <gtest/gtest.h>
#include <open3d/geometry/TriangleMesh.h>
#include <open3d/io/TriangleMeshIO.h>

#include <vector>

#include "diffustereo/geometry/primitives.h"
#include "diffustereo/texture/texture_mesh.h"
#include "diffustereo/util/testing.h"

namespace diffustereo {
namespace {

TEST(Open3dLoads, TheObjAndTheGlbWithTheirTexture) {
  TexturedMesh textured;
  textured.mesh =
      MakeRectangle(Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitX(),
                    Eigen::Vector3d::UnitY(), 0.5, 0.5);
  textured.mesh.uvs.resize(4, 2);
  textured.mesh.uvs << 0.1, 0.1, 0.9, 0.1, 0.9, 0.9, 0.1, 0.9;
  textured.mesh.face_uvs = textured.mesh.faces;  // one uv per vertex
  textured.mesh.texture = cv::Mat(64, 32, CV_8UC3, cv::Scalar(20, 120, 220));
  textured.face_view = {0, 0};
  const TexturedMeshPaths paths = WriteTexturedMesh(textured, TestDir());
  for (const auto& path : {paths.obj, paths.glb}) {
    open3d::geometry::TriangleMesh mesh;
    ASSERT_TRUE(open3d::io::ReadTriangleMesh(path.string(), mesh)) << path;
    EXPECT_EQ(mesh.triangles_.size(), 2u) << path;
    EXPECT_EQ(mesh.triangle_uvs_.size(), 6u) << path;
    // Open3D adds an empty default material's texture to an OBJ's.
    std::vector<const open3d::geometry::Image*> loaded;
    for (const auto& t : mesh.textures_)
      if (!t.IsEmpty()) loaded.push_back(&t);
    ASSERT_EQ(loaded.size(), 1u) << path;
    EXPECT_EQ(loaded[0]->width_, 32) << path;
    EXPECT_EQ(loaded[0]->height_, 64) << path;
    for (const Eigen::Vector2d& uv : mesh.triangle_uvs_) {
      EXPECT_GE(uv.minCoeff(), 0.0) << path;
      EXPECT_LE(uv.maxCoeff(), 1.0) << path;
    }
  }
}

}  // namespace
}  // namespace diffustereo
