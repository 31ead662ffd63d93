// The formats that assimp reads (.glb .gltf .fbx .dae .stl .off ...),
// behind ReadMesh (mesh_io.h); read only.
#pragma once

#include <filesystem>
#include <string>

#include "diffustereo/geometry/mesh.h"
#include "diffustereo/io/mesh_io.h"

namespace diffustereo::mesh_io_internal {

// Whether assimp reads files with this extension (lower case, with the dot).
bool AssimpReads(const std::string& extension);

// Every mesh of the file's scene merged into one, node transforms applied,
// identical vertices joined; passes TriangleMesh::Check.
TriangleMesh ReadWithAssimp(const std::filesystem::path& path,
                            const MeshReadOptions& options);

}  // namespace diffustereo::mesh_io_internal
