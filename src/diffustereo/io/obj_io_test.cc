#include <gtest/gtest.h>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "diffustereo/io/mesh_io.h"
#include "diffustereo/io/mesh_io_test_util.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/log.h"

namespace diffustereo {
namespace {

class MeshIoObj : public MeshIoTest {};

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

}  // namespace
}  // namespace diffustereo
