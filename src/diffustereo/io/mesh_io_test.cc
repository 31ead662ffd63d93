#include "diffustereo/io/mesh_io.h"

#include <gtest/gtest.h>

#include "diffustereo/io/mesh_io_test_util.h"
#include "diffustereo/util/testing.h"

namespace diffustereo {
namespace {

class MeshIoErrors : public MeshIoTest {};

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

TEST(MeshRead, AnEmptyGroupNameIsRefused) {
  MeshReadOptions o;
  o.obj_groups = {"body", ""};
  EXPECT_TRUE(Contains(ErrorOf([&] { ReadMesh("any.obj", o); }),
                       "group name is empty"));
}

}  // namespace
}  // namespace diffustereo
