// What the mesh format tests share (ply_io_test, obj_io_test,
// assimp_io_test, mesh_io_test): a scratch directory per test, error
// expectations and a small mesh.
#pragma once

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <initializer_list>
#include <string>

#include "diffustereo/geometry/mesh.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"

namespace diffustereo {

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

// Expects `read` to throw Error whose message contains every part.
inline void ExpectError(const std::function<void()>& read,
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
inline TriangleMesh MakeMesh() {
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

inline void ExpectSameGeometry(const TriangleMesh& a, const TriangleMesh& b,
                               double tolerance) {
  ASSERT_EQ(a.NumVertices(), b.NumVertices());
  ASSERT_EQ(a.NumFaces(), b.NumFaces());
  EXPECT_LE((a.vertices - b.vertices).cwiseAbs().maxCoeff(), tolerance);
  EXPECT_EQ(a.faces, b.faces);
}

}  // namespace diffustereo
