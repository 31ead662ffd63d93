#include "diffustereo/io/mesh_io.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <functional>
#include <initializer_list>
#include <limits>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/log.h"
#include "diffustereo/util/testing.h"

namespace diffustereo {
namespace {

// Each test gets its own directory, removed afterwards.
class MeshIoTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::temp_directory_path() /
           (std::string("ds_meshio_") + info->test_suite_name() + "_" +
            info->name() + "_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }

  fs::path Path(const std::string& name) const { return dir_ / name; }

  fs::path WriteText(const std::string& name, const std::string& text) const {
    const fs::path path = Path(name);
    std::ofstream out(path, std::ios::binary);
    out.write(text.data(), static_cast<std::streamsize>(text.size()));
    return path;
  }

  fs::path dir_;
};

class MeshIoPly : public MeshIoTest {};
class MeshIoObj : public MeshIoTest {};
class MeshIoAssimp : public MeshIoTest {};
class MeshIoErrors : public MeshIoTest {};

// Expects `read` to throw Error whose message contains every part.
void ExpectError(const std::function<void()>& read,
                 std::initializer_list<std::string> parts) {
  try {
    read();
    ADD_FAILURE() << "expected diffustereo::Error";
  } catch (const Error& e) {
    const std::string message = e.what();
    for (const std::string& part : parts)
      EXPECT_NE(message.find(part), std::string::npos)
          << "message '" << message << "' lacks '" << part << "'";
  }
}

// Coordinates that a float (or a short decimal) would not keep exactly.
TriangleMesh MakeMesh() {
  TriangleMesh mesh;
  mesh.vertices.resize(5, 3);
  mesh.vertices << 0.1234567890123456, -1.0 / 3.0, 2.0 / 7.0,     //
      1.0, 1e-9, -0.5,                                            //
      0.25, 1.0 + 1e-13, 0.0,                                     //
      -3.141592653589793, 2.718281828459045, 1.4142135623730951,  //
      0.0, 0.0, 1.0;
  mesh.faces.resize(4, 3);
  mesh.faces << 0, 1, 2,  //
      0, 2, 3,            //
      1, 3, 4,            //
      4, 3, 2;
  mesh.vertex_colors.resize(5, 3);
  mesh.vertex_colors << 0, 0.5, 1,  //
      0.1, 0.2, 0.3,                //
      1, 1, 1,                      //
      0.9, 0.01, 0.44,              //
      0.7, 0.6, 0.5;
  return mesh;
}

void ExpectSameGeometry(const TriangleMesh& a, const TriangleMesh& b,
                        double tolerance) {
  ASSERT_EQ(a.NumVertices(), b.NumVertices());
  ASSERT_EQ(a.NumFaces(), b.NumFaces());
  EXPECT_LE((a.vertices - b.vertices).cwiseAbs().maxCoeff(), tolerance);
  EXPECT_EQ(a.faces, b.faces);
}

template <typename T>
void AppendBigEndian(std::string* out, T value) {
  char b[sizeof(T)];
  std::memcpy(b, &value, sizeof(T));
  std::reverse(b, b + sizeof(T));  // the test machines are little-endian
  out->append(b, sizeof(T));
}

// ---------------------------------------------------------------------------
// PLY.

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

// ---------------------------------------------------------------------------
// OBJ.

TEST_F(MeshIoObj, RoundTripWithUvsTextureAndColors) {
  TriangleMesh mesh = MakeMesh();
  mesh.ComputeVertexNormals();
  mesh.uvs.resize(6, 2);
  mesh.uvs << 0, 0, 1, 0, 1, 1, 0, 1, 0.123456789, 0.987654321, 0.5, 0.25;
  mesh.face_uvs.resize(4, 3);
  mesh.face_uvs << 0, 1, 2, 0, 2, 3, 4, 5, 0, 1, 3, 5;
  mesh.texture.create(4, 8, CV_8UC3);
  cv::randu(mesh.texture, 0, 256);
  const fs::path path = Path("out/person.obj");
  WriteMesh(path, mesh);
  EXPECT_TRUE(fs::exists(Path("out/person.mtl")));
  EXPECT_TRUE(fs::exists(Path("out/person_texture.png")));

  const TriangleMesh back = ReadMesh(path);
  ExpectSameGeometry(mesh, back, 1e-12);
  EXPECT_EQ(mesh.vertices, back.vertices);  // shortest round-trip decimals
  EXPECT_EQ(mesh.uvs, back.uvs);
  EXPECT_EQ(mesh.face_uvs, back.face_uvs);
  ASSERT_TRUE(back.HasColors());
  EXPECT_LE((mesh.vertex_colors - back.vertex_colors).cwiseAbs().maxCoeff(),
            1.0 / 255);
  ASSERT_EQ(back.vertex_normals.rows(), 5);
  EXPECT_LE((mesh.vertex_normals - back.vertex_normals).cwiseAbs().maxCoeff(),
            1e-12);
  ASSERT_FALSE(back.texture.empty());
  EXPECT_EQ(back.texture.type(), CV_8UC3);
  EXPECT_EQ(cv::norm(back.texture, mesh.texture, cv::NORM_INF), 0);
}

TEST_F(MeshIoObj, PlainRoundTripWritesNoMtl) {
  TriangleMesh mesh = MakeMesh();
  mesh.vertex_colors.resize(0, 3);
  const fs::path path = Path("plain.obj");
  WriteMesh(path, mesh);
  EXPECT_FALSE(fs::exists(Path("plain.mtl")));
  const TriangleMesh back = ReadMesh(path);
  EXPECT_EQ(mesh.vertices, back.vertices);
  EXPECT_EQ(mesh.faces, back.faces);
  EXPECT_FALSE(back.HasColors());
  EXPECT_FALSE(back.HasUvs());
}

const char kGroups[] =
    "# groups\n"
    "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\n"
    "v 5 5 5\n"  // used by no face
    "g body\n"
    "f 1 2 3\n"
    "g hair\n"
    "f 2 4 3\n"
    "o cloth\n"
    "f 1 2 4\n"
    "g body\n"
    "f 3 4 1\n";

TEST_F(MeshIoObj, CutsAndCorruptionFailCleanly) {
  TriangleMesh mesh = MakeMesh();
  mesh.ComputeVertexNormals();
  mesh.uvs = MatrixX2dR::Constant(3, 2, 0.5);
  mesh.face_uvs = MatrixX3iR::Constant(4, 3, 2);
  WriteMesh(Path("full.obj"), mesh);
  const std::string bytes = ReadFile(Path("full.obj")) + kGroups;
  const LogLevel level = GetLogLevel();
  SetLogLevel(LogLevel::kError);  // corrupt files warn a lot
  cv::RNG rng(11);
  for (int trial = 0; trial < 150; ++trial) {
    std::string corrupt = bytes.substr(
        0, trial % 2 ? bytes.size()
                     : rng.uniform(0, static_cast<int>(bytes.size())));
    for (int k = 0; k < 2 && !corrupt.empty(); ++k)
      corrupt[rng.uniform(0, static_cast<int>(corrupt.size()))] =
          "/ -#\n0123456789fgv."[rng.uniform(0, 19)];
    WriteText("corrupt.obj", corrupt);
    try {  // an Error or a valid mesh, never a crash
      ReadMesh(Path("corrupt.obj"));
    } catch (const Error&) {
    }
  }
  SetLogLevel(level);
}

TEST_F(MeshIoObj, GroupFilterKeepsFacesOfGroupAndAllVertices) {
  const fs::path path = WriteText("groups.obj", kGroups);
  EXPECT_EQ(ReadMesh(path).NumFaces(), 4);

  MeshReadOptions body;
  body.obj_groups = {"body"};
  const TriangleMesh mesh = ReadMesh(path, body);
  EXPECT_EQ(mesh.NumVertices(), 5);  // not renumbered
  ASSERT_EQ(mesh.NumFaces(), 2);
  EXPECT_EQ(mesh.faces.row(0), Eigen::RowVector3i(0, 1, 2));
  EXPECT_EQ(mesh.faces.row(1), Eigen::RowVector3i(2, 3, 0));

  MeshReadOptions hair;
  hair.obj_groups = {"hair"};
  EXPECT_EQ(ReadMesh(path, hair).NumFaces(), 2);  // "o" keeps the group
  MeshReadOptions cloth;
  cloth.obj_groups = {"cloth"};
  EXPECT_EQ(ReadMesh(path, cloth).NumFaces(), 2);
  MeshReadOptions two;
  two.obj_groups = {"hair", "body"};
  EXPECT_EQ(ReadMesh(path, two).NumFaces(), 4);

  MeshReadOptions missing;
  missing.obj_groups = {"shoes"};
  ExpectError([&] { ReadMesh(path, missing); },
              {"groups.obj", "'shoes' not found", "hair"});
}

TEST_F(MeshIoObj, NegativeIndicesAndCornerForms) {
  const fs::path path = WriteText("neg.obj",
                                  "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
                                  "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
                                  "f -4/-4 -3/-3 -2/-2 -1/-1\n"
                                  "v 2 2 0\n"
                                  "vt 0.5 0.5\n"
                                  "f 2/2 -1/-1 3/3\n");
  const TriangleMesh mesh = ReadMesh(path);
  ASSERT_EQ(mesh.NumFaces(), 3);
  EXPECT_EQ(mesh.faces.row(0), Eigen::RowVector3i(0, 1, 2));
  EXPECT_EQ(mesh.faces.row(1), Eigen::RowVector3i(0, 2, 3));
  EXPECT_EQ(mesh.faces.row(2), Eigen::RowVector3i(1, 4, 2));
  ASSERT_TRUE(mesh.HasUvs());
  EXPECT_EQ(mesh.face_uvs, mesh.faces);
  EXPECT_EQ(mesh.uvs(4, 0), 0.5);

  const TriangleMesh normals = ReadMesh(
      WriteText("vn.obj",
                "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\nvn 0 0 1\n"
                "vn 0 0 1\n"
                "f 1//1 2//2 3//3\nf 1/1/1 3/1/3 2/1/2\n"));
  ASSERT_EQ(normals.NumFaces(), 2);
  EXPECT_EQ(normals.faces.row(1), Eigen::RowVector3i(0, 2, 1));
  EXPECT_EQ(normals.vertex_normals.rows(), 3);  // one normal per vertex
  EXPECT_FALSE(normals.HasUvs());               // not every face has vt
}

TEST_F(MeshIoObj, TruncatedAndMalformedLinesFail) {
  ExpectError([&] { ReadMesh(WriteText("v.obj", "v 1 2 3\nv 1.0 2.0\n")); },
              {"v.obj:2:", "truncated vertex"});
  ExpectError(
      [&] { ReadMesh(WriteText("f.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1\n")); },
      {"f.obj:4:", "truncated face"});
  ExpectError([&] { ReadMesh(WriteText("word.obj", "v 0 0 0\nv 1 0 zero\n")); },
              {"word.obj:2:", "malformed number 'zero'"});
  ExpectError(
      [&] {
        ReadMesh(
            WriteText("corner.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/x 2 3\n"));
      },
      {"corner.obj:4:", "malformed index 'x'"});
  ExpectError([&] { ReadMesh(WriteText("vt.obj", "v 0 0 0\nvt 0.5\n")); },
              {"vt.obj:2:", "truncated texture coordinate"});
}

TEST_F(MeshIoObj, BadIndicesAndValuesFail) {
  ExpectError(
      [&] {
        ReadMesh(
            WriteText("range.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n"));
      },
      {"range.obj:4:", "vertex 9", "3"});
  ExpectError(
      [&] {
        ReadMesh(WriteText("zero.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n"));
      },
      {"zero.obj:4:", "vertex 0"});
  ExpectError(
      [&] {
        ReadMesh(WriteText("neg.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -4 1 2\n"));
      },
      {"neg.obj:4:", "vertex -4"});
  ExpectError(
      [&] {
        ReadMesh(WriteText("uv.obj",
                           "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\n"
                           "f 1/1 2/2 3/1\n"));
      },
      {"uv.obj:5:", "texture coordinate 2"});
  ExpectError([&] { ReadMesh(WriteText("nan.obj", "v 0 NaN 0\n")); },
              {"nan.obj:1:", "NaN"});
  ExpectError([&] { ReadMesh(WriteText("inf.obj", "v 0 0 -inf\n")); },
              {"inf.obj:1:", "NaN or Inf"});
  ExpectError([&] { ReadMesh(WriteText("empty.obj", "# nothing\n")); },
              {"empty.obj", "no vertices"});
}

TEST_F(MeshIoObj, MissingTextureOrMtlOnlyWarns) {
  const std::string obj =
      "mtllib m.mtl\nusemtl skin\nv 0 0 0\nv 1 0 0\nv 0 1 0\n"
      "vt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n";
  const fs::path no_mtl = WriteText("no_mtl.obj", obj);
  EXPECT_TRUE(ReadMesh(no_mtl).texture.empty());

  WriteText("m.mtl", "newmtl skin\nKd 1 1 1\nmap_Kd -s 1 1 1 gone.png\n");
  const TriangleMesh mesh = ReadMesh(no_mtl);
  EXPECT_TRUE(mesh.texture.empty());
  EXPECT_EQ(mesh.NumFaces(), 1);
  EXPECT_TRUE(mesh.HasUvs());

  // With the texture in a subfolder, relative to the MTL.
  fs::create_directories(Path("tex"));
  cv::imwrite(Path("tex/skin.png").string(),
              cv::Mat(2, 3, CV_8UC3, cv::Scalar(1, 2, 3)));
  WriteText("m.mtl", "newmtl skin\nmap_Kd -clamp on tex\\skin.png\n");
  const TriangleMesh textured = ReadMesh(no_mtl);
  ASSERT_FALSE(textured.texture.empty());
  EXPECT_EQ(textured.texture.cols, 3);
}

// ---------------------------------------------------------------------------
// Errors common to all formats.

TEST_F(MeshIoErrors, MissingFileAndUnknownExtension) {
  for (const char* name : {"none.ply", "none.obj", "none.off", "none.glb"})
    ExpectError([&] { ReadMesh(Path(name)); }, {name, "not found"});
  ExpectError([&] { ReadMesh(WriteText("mesh.xyz123", "0 0 0\n")); },
              {"mesh.xyz123", "unknown mesh format"});
  ExpectError([&] { ReadMesh(WriteText("mesh", "0 0 0\n")); },
              {"mesh", "unknown mesh format"});
  ExpectError([&] { WriteMesh(Path("out.xyz123"), MakeMesh()); },
              {"out.xyz123", "cannot write"});
  MeshReadOptions groups;
  groups.obj_groups = {"body"};
  ExpectError([&] { ReadMesh(Path("a.ply"), groups); }, {"a.ply", ".obj"});
}

TEST_F(MeshIoErrors, WriteRejectsInvalidMesh) {
  TriangleMesh mesh = MakeMesh();
  mesh.faces(0, 0) = 99;
  ExpectError([&] { WriteMesh(Path("bad.ply"), mesh); }, {"bad.ply"});
  EXPECT_FALSE(fs::exists(Path("bad.ply")));
}

// ---------------------------------------------------------------------------
// Assimp formats.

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

TEST(MeshRead, AnEmptyGroupNameIsRefused) {
  MeshReadOptions o;
  o.obj_groups = {"body", ""};
  EXPECT_TRUE(Contains(ErrorOf([&] { ReadMesh("any.obj", o); }),
                       "group name is empty"));
}

}  // namespace
}  // namespace diffustereo
