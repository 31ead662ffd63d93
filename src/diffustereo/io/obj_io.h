// OBJ (+ MTL) reading and writing behind ReadMesh / WriteMesh (mesh_io.h
// lists the forms read and written; call those rather than these).
#pragma once

#include <filesystem>

#include "diffustereo/geometry/mesh.h"
#include "diffustereo/io/mesh_io.h"

namespace diffustereo::mesh_io_internal {

// The mesh of a .obj file (groups filtered by options.obj_groups, texture
// from the MTL's map_Kd); passes TriangleMesh::Check. Error naming the file
// on every failure.
TriangleMesh ReadObj(const std::filesystem::path& path,
                     const MeshReadOptions& options);

// Writes a checked `mesh` atomically; with a texture also <stem>.mtl and
// <stem>_texture.png next to it.
void WriteObj(const std::filesystem::path& path, const TriangleMesh& mesh);

}  // namespace diffustereo::mesh_io_internal
