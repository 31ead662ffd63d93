#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "diffustereo/io/mesh_io.h"
#include "diffustereo/io/mesh_io_test_util.h"
#include "diffustereo/util/file.h"

namespace diffustereo {
namespace {

class MeshIoPly : public MeshIoTest {};

template <typename T>
void AppendBigEndian(std::string* out, T value) {
  char b[sizeof(T)];
  std::memcpy(b, &value, sizeof(T));
  std::reverse(b, b + sizeof(T));  // the test machines are little-endian
  out->append(b, sizeof(T));
}

TEST_F(MeshIoPly, BinaryRoundTripExact) {
  TriangleMesh mesh = MakeMesh();
  mesh.ComputeVertexNormals();
  const fs::path path = Path("mesh.ply");
  WriteMesh(path, mesh);
  EXPECT_NE(ReadFile(path).find("binary_little_endian"), std::string::npos);
  const TriangleMesh back = ReadMesh(path);
  ExpectSameGeometry(mesh, back, 1e-12);
  EXPECT_EQ(mesh.vertices, back.vertices);  // double: bit-exact
  ASSERT_TRUE(back.HasColors());
  EXPECT_LE((mesh.vertex_colors - back.vertex_colors).cwiseAbs().maxCoeff(),
            1.0 / 255);
  ASSERT_EQ(back.vertex_normals.rows(), 5);
  EXPECT_LE((mesh.vertex_normals - back.vertex_normals).cwiseAbs().maxCoeff(),
            1e-6);  // stored as float
  EXPECT_FALSE(back.HasUvs());
}

TEST_F(MeshIoPly, AsciiRoundTripExact) {
  const TriangleMesh mesh = MakeMesh();
  const fs::path path = Path("mesh.ply");
  WriteMesh(path, mesh, {PlyFormat::kAscii});
  EXPECT_NE(ReadFile(path).find("format ascii 1.0"), std::string::npos);
  const TriangleMesh back = ReadMesh(path);
  ExpectSameGeometry(mesh, back, 1e-12);
  ASSERT_TRUE(back.HasColors());
  EXPECT_LE((mesh.vertex_colors - back.vertex_colors).cwiseAbs().maxCoeff(),
            1.0 / 255);
  EXPECT_EQ(back.vertex_normals.rows(), 0);
}

TEST_F(MeshIoPly, UvsAndTextureRoundTrip) {
  TriangleMesh mesh = MakeMesh();
  mesh.uvs.resize(3, 2);
  mesh.uvs << 0, 0, 1, 0, 0.5, 1;
  mesh.face_uvs.resize(4, 3);
  mesh.face_uvs << 0, 1, 2, 2, 1, 0, 0, 0, 1, 1, 2, 2;
  mesh.texture = cv::Mat(4, 6, CV_8UC3, cv::Scalar(10, 20, 30));
  const fs::path path = Path("tex.ply");
  WriteMesh(path, mesh);
  EXPECT_TRUE(fs::exists(Path("tex_texture.png")));
  const TriangleMesh back = ReadMesh(path);
  ExpectSameGeometry(mesh, back, 1e-12);
  ASSERT_TRUE(back.HasUvs());
  ASSERT_EQ(back.face_uvs.rows(), 4);
  for (int f = 0; f < 4; ++f)
    for (int k = 0; k < 3; ++k)
      EXPECT_NEAR((mesh.uvs.row(mesh.face_uvs(f, k)) -
                   back.uvs.row(back.face_uvs(f, k)))
                      .norm(),
                  0, 1e-7);
  ASSERT_FALSE(back.texture.empty());
  EXPECT_EQ(cv::norm(back.texture, mesh.texture, cv::NORM_INF), 0);

  const TriangleMesh no_texture = ReadMesh(path, {{}, false});
  EXPECT_TRUE(no_texture.texture.empty());
}

TEST_F(MeshIoPly, BigEndianWithOddPropertyOrderAndUnknownProperties) {
  std::string bytes =
      "ply\n"
      "format binary_big_endian 1.0\n"
      "comment hand-made\n"
      "element vertex 3\n"
      "property float y\n"
      "property double x\n"
      "property list uchar int junk\n"
      "property short flags\n"
      "property float z\n"
      "property uchar red\n"
      "property uchar green\n"
      "property uchar blue\n"
      "element face 1\n"
      "property uchar flags\n"
      "property list uint ushort vertex_index\n"
      "element extra 2\n"
      "property int value\n"
      "end_header\n";
  const double xs[3] = {0.5, -1.25, 3.0};
  const float ys[3] = {1.5f, 2.0f, -0.75f};
  const float zs[3] = {0.0f, 10.0f, 0.125f};
  for (int i = 0; i < 3; ++i) {
    AppendBigEndian<float>(&bytes, ys[i]);
    AppendBigEndian<double>(&bytes, xs[i]);
    AppendBigEndian<uint8_t>(&bytes, 2);
    AppendBigEndian<int32_t>(&bytes, 7);
    AppendBigEndian<int32_t>(&bytes, -7);
    AppendBigEndian<int16_t>(&bytes, 42);
    AppendBigEndian<float>(&bytes, zs[i]);
    AppendBigEndian<uint8_t>(&bytes, static_cast<uint8_t>(i * 100));
    AppendBigEndian<uint8_t>(&bytes, 255);
    AppendBigEndian<uint8_t>(&bytes, 0);
  }
  AppendBigEndian<uint8_t>(&bytes, 9);
  AppendBigEndian<uint32_t>(&bytes, 3);
  for (int v : {2, 0, 1})
    AppendBigEndian<uint16_t>(&bytes, static_cast<uint16_t>(v));
  AppendBigEndian<int32_t>(&bytes, 1);
  AppendBigEndian<int32_t>(&bytes, 2);

  const TriangleMesh mesh = ReadMesh(WriteText("be.ply", bytes));
  ASSERT_EQ(mesh.NumVertices(), 3);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(mesh.vertices(i, 0), xs[i]);
    EXPECT_EQ(mesh.vertices(i, 1), ys[i]);
    EXPECT_EQ(mesh.vertices(i, 2), zs[i]);
    EXPECT_DOUBLE_EQ(mesh.vertex_colors(i, 0), i * 100 / 255.0);
    EXPECT_DOUBLE_EQ(mesh.vertex_colors(i, 1), 1.0);
  }
  ASSERT_EQ(mesh.NumFaces(), 1);
  EXPECT_EQ(mesh.faces.row(0), Eigen::RowVector3i(2, 0, 1));
}

TEST_F(MeshIoPly, PolygonsAreFanTriangulated) {
  const fs::path path = WriteText("quad.ply",
                                  "ply\r\nformat ascii 1.0\r\n"
                                  "element vertex 5\r\n"
                                  "property float x\r\nproperty float y\r\n"
                                  "property float z\r\n"
                                  "element face 2\r\n"
                                  "property list uchar int vertex_indices\r\n"
                                  "end_header\r\n"
                                  "0 0 0\r\n1 0 0\r\n1 1 0\r\n0 1 0\r\n"
                                  "0.5 0.5 1\r\n"
                                  "4 0 1 2 3\r\n3 0 1 4\r\n");
  const TriangleMesh mesh = ReadMesh(path);
  ASSERT_EQ(mesh.NumFaces(), 3);
  EXPECT_EQ(mesh.faces.row(0), Eigen::RowVector3i(0, 1, 2));
  EXPECT_EQ(mesh.faces.row(1), Eigen::RowVector3i(0, 2, 3));
  EXPECT_EQ(mesh.faces.row(2), Eigen::RowVector3i(0, 1, 4));
  EXPECT_NEAR(mesh.vertices(4, 2), 1.0, 0);
}

TEST_F(MeshIoPly, TruncatedBinaryFails) {
  const fs::path full = Path("full.ply");
  WriteMesh(full, MakeMesh());
  const std::string bytes = ReadFile(full);
  const size_t data = bytes.find("end_header\n") + 11;
  // Cut inside the third vertex (3 doubles + 3 uchar = 27 bytes each).
  WriteText("cut.ply", bytes.substr(0, data + 2 * 27 + 5));
  ExpectError(
      [&] { ReadMesh(Path("cut.ply")); },
      {"cut.ply", "truncated", "expected 5 vertices", "file ends after 2"});
  // Cut inside the faces.
  WriteText("cut_faces.ply", bytes.substr(0, bytes.size() - 3));
  ExpectError([&] { ReadMesh(Path("cut_faces.ply")); },
              {"cut_faces.ply", "expected 4 faces", "file ends after 3"});
}

TEST_F(MeshIoPly, TruncatedAsciiFails) {
  const fs::path full = Path("full.ply");
  WriteMesh(full, MakeMesh(), {PlyFormat::kAscii});
  const std::string bytes = ReadFile(full);
  const size_t data = bytes.find("end_header\n") + 11;
  WriteText("cut.ply", bytes.substr(0, data + (bytes.size() - data) / 3));
  ExpectError([&] { ReadMesh(Path("cut.ply")); },
              {"cut.ply", "truncated PLY data", "expected 5 vertices"});
  WriteText("cut_header.ply", bytes.substr(0, data - 5));
  ExpectError([&] { ReadMesh(Path("cut_header.ply")); },
              {"cut_header.ply", "truncated PLY header"});
}

TEST_F(MeshIoPly, CutsAndCorruptionFailCleanly) {
  TriangleMesh mesh = MakeMesh();
  mesh.ComputeVertexNormals();
  for (PlyFormat format : {PlyFormat::kBinary, PlyFormat::kAscii}) {
    const fs::path full = Path("full.ply");
    WriteMesh(full, mesh, {format});
    const std::string bytes = ReadFile(full);
    const fs::path cut = Path("cut.ply");
    // Every 7th length (files on /tmp are slow to write), and the last ones.
    for (size_t size = 0; size + 1 < bytes.size();
         size += size + 16 < bytes.size() ? 7 : 1) {
      WriteText("cut.ply", bytes.substr(0, size));
      if (format == PlyFormat::kBinary) {
        EXPECT_THROW(ReadMesh(cut), Error) << "cut at " << size;
      } else {
        try {  // dropping digits of the last index can still parse
          ReadMesh(cut);
        } catch (const Error&) {
        }
      }
    }
    // Random byte corruption: an Error or a valid mesh, never a crash.
    cv::RNG rng(7);
    for (int trial = 0; trial < 60; ++trial) {
      std::string corrupt = bytes;
      for (int k = 0; k < 3; ++k)
        corrupt[rng.uniform(0, static_cast<int>(corrupt.size()))] =
            static_cast<char>(rng.uniform(0, 256));
      WriteText("corrupt.ply", corrupt);
      try {
        ReadMesh(Path("corrupt.ply"));
      } catch (const Error&) {
      }
    }
  }
}

TEST_F(MeshIoPly, BadDataFails) {
  const std::string header =
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
      "property float y\nproperty float z\nelement face 1\n"
      "property list uchar int vertex_indices\nend_header\n";
  ExpectError(
      [&] {
        ReadMesh(WriteText("range.ply", header + "0 0 0\n1 0 0\n0 1 0\n"
                                                 "3 0 1 3\n"));
      },
      {"range.ply", "face 0", "vertex 3"});
  ExpectError(
      [&] {
        ReadMesh(WriteText("nan.ply", header + "0 0 0\nnan 0 0\n0 1 0\n"
                                               "3 0 1 2\n"));
      },
      {"nan.ply", "vertex 1", "NaN"});
  ExpectError(
      [&] {
        ReadMesh(WriteText("word.ply", header + "0 0 0\n1 x 0\n0 1 0\n"
                                                "3 0 1 2\n"));
      },
      {"word.ply", "malformed number 'x'"});
  ExpectError(
      [&] {
        ReadMesh(WriteText("small.ply", header + "0 0 0\n1 0 0\n0 1 0\n"
                                                 "2 0 1\n"));
      },
      {"small.ply", "face 0", "2 vertices"});
  ExpectError([&] { ReadMesh(WriteText("text.ply", "hello\n")); },
              {"text.ply", "not a PLY"});
  ExpectError(
      [&] { ReadMesh(WriteText("noend.ply", "ply\nformat ascii 1.0\n")); },
      {"noend.ply", "truncated PLY header"});
  ExpectError(
      [&] {
        ReadMesh(WriteText("fmt.ply",
                           "ply\nformat binary_middle 1.0\n"
                           "end_header\n"));
      },
      {"fmt.ply", "bad PLY header", "binary_middle"});
  ExpectError(
      [&] {
        ReadMesh(WriteText("type.ply",
                           "ply\nformat ascii 1.0\nelement vertex 1\n"
                           "property quad x\nend_header\n"));
      },
      {"type.ply", "line 4", "quad"});
}

}  // namespace
}  // namespace diffustereo
