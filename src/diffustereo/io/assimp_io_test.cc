#include <gtest/gtest.h>

#include <cstdint>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "diffustereo/io/mesh_io.h"
#include "diffustereo/io/mesh_io_test_util.h"

namespace diffustereo {
namespace {

class MeshIoAssimp : public MeshIoTest {};

TEST_F(MeshIoAssimp, ReadsOff) {
  const TriangleMesh mesh = ReadMesh(WriteText("square.off",
                                               "OFF\n4 2 0\n"
                                               "0 0 0\n2 0 0\n2 1 0\n0 1 0\n"
                                               "3 0 1 2\n3 0 2 3\n"));
  EXPECT_EQ(mesh.NumVertices(), 4);  // identical vertices joined
  EXPECT_EQ(mesh.NumFaces(), 2);
  EXPECT_NEAR(mesh.SurfaceArea(), 2.0, 1e-12);
  EXPECT_NEAR(mesh.MaxCorner().x(), 2.0, 0);
}

TEST_F(MeshIoAssimp, ReadsAsciiStl) {
  std::string stl = "solid square\n";
  const char* tris[2][3] = {{"0 0 0", "1 0 0", "1 1 0"},
                            {"0 0 0", "1 1 0", "0 1 0"}};
  for (const auto& tri : tris) {
    stl += "facet normal 0 0 1\nouter loop\n";
    for (const char* v : tri) stl += std::string("vertex ") + v + "\n";
    stl += "endloop\nendfacet\n";
  }
  stl += "endsolid square\n";
  const TriangleMesh mesh = ReadMesh(WriteText("square.STL", stl));
  EXPECT_EQ(mesh.NumVertices(), 4);
  ASSERT_EQ(mesh.NumFaces(), 2);
  EXPECT_NEAR(mesh.SurfaceArea(), 1.0, 1e-12);
  EXPECT_GT(mesh.FaceNormals()(0, 2), 0.99);  // winding kept
}

template <typename T>
void AppendLittle(std::string* out, const std::vector<T>& values) {
  out->append(reinterpret_cast<const char*>(values.data()),
              values.size() * sizeof(T));
}

// A one-quad GLB with UVs, a node translation and an embedded PNG texture.
std::string MakeGlb(const cv::Mat& texture) {
  std::string bin;
  AppendLittle<float>(&bin, {0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0});  // 48 B
  AppendLittle<float>(&bin, {0, 1, 1, 1, 1, 0, 0, 0});              // 32 B
  AppendLittle<uint16_t>(&bin, {0, 1, 2, 0, 2, 3});                 // 12 B
  std::vector<uchar> png;
  cv::imencode(".png", texture, png);
  AppendLittle<uchar>(&bin, png);
  const std::string json =
      R"({"asset":{"version":"2.0"},"scene":0,"scenes":[{"nodes":[0]}],)"
      R"("nodes":[{"mesh":0,"translation":[0,0,2]}],)"
      R"("meshes":[{"primitives":[{"attributes":{"POSITION":0,)"
      R"("TEXCOORD_0":1},"indices":2,"material":0}]}],)"
      R"("materials":[{"pbrMetallicRoughness":{"baseColorTexture":)"
      R"({"index":0}}}],"textures":[{"source":0}],)"
      R"("images":[{"bufferView":3,"mimeType":"image/png"}],)"
      R"("accessors":[{"bufferView":0,"componentType":5126,"count":4,)"
      R"("type":"VEC3","min":[0,0,0],"max":[1,1,0]},)"
      R"({"bufferView":1,"componentType":5126,"count":4,"type":"VEC2"},)"
      R"({"bufferView":2,"componentType":5123,"count":6,"type":"SCALAR"}],)"
      R"("bufferViews":[{"buffer":0,"byteOffset":0,"byteLength":48},)"
      R"({"buffer":0,"byteOffset":48,"byteLength":32},)"
      R"({"buffer":0,"byteOffset":80,"byteLength":12},)"
      R"({"buffer":0,"byteOffset":92,"byteLength":)" +
      std::to_string(png.size()) + R"(}],"buffers":[{"byteLength":)" +
      std::to_string(bin.size()) + "}]}";
  std::string json_chunk = json;
  json_chunk.append((4 - json_chunk.size() % 4) % 4, ' ');
  std::string bin_chunk = bin;
  bin_chunk.append((4 - bin_chunk.size() % 4) % 4, '\0');
  std::string glb = "glTF";
  const auto total =
      static_cast<uint32_t>(12 + 8 + json_chunk.size() + 8 + bin_chunk.size());
  AppendLittle<uint32_t>(&glb, {2, total});
  AppendLittle<uint32_t>(
      &glb, {static_cast<uint32_t>(json_chunk.size()), 0x4E4F534Au});  // "JSON"
  glb += json_chunk;
  AppendLittle<uint32_t>(
      &glb, {static_cast<uint32_t>(bin_chunk.size()), 0x004E4942u});  // "BIN\0"
  glb += bin_chunk;
  return glb;
}

TEST_F(MeshIoAssimp, ReadsGlbWithEmbeddedTexture) {
  cv::Mat texture(4, 5, CV_8UC3);
  cv::randu(texture, 0, 256);
  const fs::path path = WriteText("quad.glb", MakeGlb(texture));
  const TriangleMesh mesh = ReadMesh(path);
  ASSERT_EQ(mesh.NumVertices(), 4);
  ASSERT_EQ(mesh.NumFaces(), 2);
  EXPECT_NEAR(mesh.SurfaceArea(), 1.0, 1e-6);
  EXPECT_NEAR(mesh.MinCorner().z(), 2.0, 1e-6);  // node translation applied
  EXPECT_NEAR(mesh.MaxCorner().z(), 2.0, 1e-6);
  ASSERT_TRUE(mesh.HasUvs());
  // glTF stores v downwards; we get OBJ convention (v up).
  for (int i = 0; i < 4; ++i) {
    EXPECT_NEAR(mesh.uvs(i, 0), mesh.vertices(i, 0), 1e-6);
    EXPECT_NEAR(mesh.uvs(i, 1), mesh.vertices(i, 1), 1e-6);
  }
  ASSERT_FALSE(mesh.texture.empty());
  EXPECT_EQ(cv::norm(mesh.texture, texture, cv::NORM_INF), 0);

  MeshReadOptions no_texture;
  no_texture.load_texture = false;
  EXPECT_TRUE(ReadMesh(path, no_texture).texture.empty());
  ExpectError([&] { ReadMesh(WriteText("bad.glb", "glTF garbage")); },
              {"bad.glb", "cannot read mesh"});
}

}  // namespace
}  // namespace diffustereo
