#include "diffustereo/io/mesh_io.h"

#include <algorithm>
#include <cstring>
#include <string>

#include "diffustereo/io/assimp_io.h"
#include "diffustereo/io/image.h"
#include "diffustereo/io/mesh_io_internal.h"
#include "diffustereo/io/obj_io.h"
#include "diffustereo/io/ply_io.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/log.h"

// PLY and OBJ are parsed by hand rather than through assimp: assimp reorders
// and splits vertices (which breaks morph-target / body-model vertex
// indices), silently accepts truncated files, and cannot filter OBJ groups
// without renumbering. Everything else goes through assimp.

namespace diffustereo {

namespace mesh_io_internal {

// File names inside mesh files are often written on Windows.
fs::path ReferencedPath(const fs::path& dir, std::string_view name) {
  std::string fixed(Trim(name));
  std::replace(fixed.begin(), fixed.end(), '\\', '/');
  const fs::path p(fixed);
  return p.is_absolute() ? p : dir / p;
}

fs::path DirOf(const fs::path& path) {
  return path.has_parent_path() ? path.parent_path() : fs::path(".");
}

// A missing texture should not stop a reconstruction: warn and go on.
cv::Mat LoadTextureOrWarn(const fs::path& texture, const fs::path& referrer) {
  std::error_code ec;
  if (!fs::is_regular_file(texture, ec)) {
    LogWarning("{}: texture {} not found; continuing without texture",
               referrer.string(), texture.string());
    return {};
  }
  return ReadColorImage(texture);
}

MatrixX3dR ToMatrixX3(const std::vector<double>& values) {
  MatrixX3dR m(static_cast<Eigen::Index>(values.size() / 3), 3);
  if (!values.empty()) std::memcpy(m.data(), values.data(), values.size() * 8);
  return m;
}

MatrixX3iR ToMatrixX3(const std::vector<int>& values) {
  MatrixX3iR m(static_cast<Eigen::Index>(values.size() / 3), 3);
  if (!values.empty())
    std::memcpy(m.data(), values.data(), values.size() * sizeof(int));
  return m;
}

MatrixX2dR ToMatrixX2(const std::vector<double>& values) {
  MatrixX2dR m(static_cast<Eigen::Index>(values.size() / 2), 2);
  if (!values.empty()) std::memcpy(m.data(), values.data(), values.size() * 8);
  return m;
}

}  // namespace mesh_io_internal

void MeshReadOptions::Check() const {
  for (const std::string& g : obj_groups)
    if (g.empty()) Fail("mesh: an OBJ group name is empty");
}

TriangleMesh ReadMesh(const fs::path& path, const MeshReadOptions& options) {
  options.Check();
  const std::string ext = LowerExtension(path);
  if (!options.obj_groups.empty() && ext != ".obj")
    Fail("{}: group filtering (obj_groups) needs an .obj file", path.string());
  if (ext == ".ply") return mesh_io_internal::ReadPly(path, options);
  if (ext == ".obj") return mesh_io_internal::ReadObj(path, options);
  if (ext.empty() || !mesh_io_internal::AssimpReads(ext))
    Fail(
        "{}: unknown mesh format '{}' (expected .ply, .obj or a format "
        "assimp reads, e.g. .glb .gltf .fbx .dae .stl .off)",
        path.string(), ext);
  RequireFile(path, "mesh file");
  return mesh_io_internal::ReadWithAssimp(path, options);
}

void WriteMesh(const fs::path& path, const TriangleMesh& mesh,
               const MeshWriteOptions& options) {
  const std::string ext = LowerExtension(path);
  if (ext != ".ply" && ext != ".obj")
    Fail("{}: cannot write mesh format '{}' (use .ply or .obj)", path.string(),
         ext);
  mesh.Check(path.string());
  if (ext == ".ply")
    mesh_io_internal::WritePly(path, mesh, options);
  else
    mesh_io_internal::WriteObj(path, mesh);
}

}  // namespace diffustereo
