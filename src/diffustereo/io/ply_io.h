// PLY reading and writing behind ReadMesh / WriteMesh (mesh_io.h lists the
// forms read and written; call those rather than these).
#pragma once

#include <filesystem>

#include "diffustereo/geometry/mesh.h"
#include "diffustereo/io/mesh_io.h"

namespace diffustereo::mesh_io_internal {

// The mesh of a .ply file; passes TriangleMesh::Check. Error naming the file
// on every failure.
TriangleMesh ReadPly(const std::filesystem::path& path,
                     const MeshReadOptions& options);

// Writes a checked `mesh` atomically, its texture (if any) to
// <stem>_texture.png next to it.
void WritePly(const std::filesystem::path& path, const TriangleMesh& mesh,
              const MeshWriteOptions& options);

}  // namespace diffustereo::mesh_io_internal
