// Binary glTF 2.0 (.glb) of a textured mesh, through tinygltf: one mesh
// with POSITION, NORMAL and TEXCOORD_0, its texture embedded as PNG in the
// binary chunk, an unlit-looking material (metallic 0, roughness 1).
// Coordinates as stored: the capture's world frame (metres).
#pragma once

#include <string>

#include "diffustereo/geometry/mesh.h"

namespace diffustereo {

// The .glb file's bytes. glTF vertices are the distinct (vertex, uv) pairs of
// the face corners; glTF's v points down, so t_gltf = 1 - t_obj. Throws
// Error if the mesh has no faces, UVs or texture.
std::string EncodeGlb(const TriangleMesh& mesh);

}  // namespace diffustereo
