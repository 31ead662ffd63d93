// Mesh files: reading and atomic writing of TriangleMesh.
//
// Formats, chosen by the (case-insensitive) extension:
//  - .ply: ascii, binary_little_endian and binary_big_endian 1.0; vertex
//    x y z (any numeric type), optional nx ny nz, red green blue, per-vertex
//    s t / u v; faces as vertex_indices / vertex_index lists (polygons are
//    fan-triangulated), optional MeshLab per-face "texcoord" list and
//    "comment TextureFile NAME".
//  - .obj (+ .mtl): v x y z [w | r g b] (colours in 0..1, or 0..255 when
//    some value exceeds 1.5), vt, vn (kept as vertex_normals only when every
//    face corner of vertex i uses normal i), f (v, v/vt, v//vn, v/vt/vn,
//    negative indices; polygons fan-triangulated), g / o groups, mtllib /
//    usemtl with map_Kd (relative to the MTL) as the texture; one texture
//    only (the first used, with a warning if faces use several).
//  - anything else assimp reads (.glb .gltf .fbx .dae .stl .off ...): all
//    meshes of the scene merged into one, node transforms applied. Identical
//    vertices are joined (STL/OFF loaders split them per face), so the vertex
//    order is assimp's; use PLY or OBJ where vertex order matters. Units are
//    those of the file (FBX is often centimetres).
// Coordinates are returned as stored (metres for diffustereo's own files).
// Every failure throws Error naming the file and the problem (missing file,
// truncated data, malformed number, index out of range, NaN/Inf).
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "diffustereo/geometry/mesh.h"

namespace diffustereo {

struct MeshReadOptions {
  // OBJ only: keep only faces of these groups ("g NAME" / "o NAME"); empty =
  // all. A name that is not in the file is an Error. Vertices are NOT
  // renumbered (unused vertices stay, so morph-target vertex indices stay
  // valid).
  std::vector<std::string> obj_groups;
  // Load the texture image (OBJ map_Kd, PLY TextureFile comment, assimp base
  // colour / diffuse texture). A missing texture file is only a warning.
  bool load_texture = true;
  void Check() const;  // Error on an empty group name
};

// Reads a mesh; see the format list above. The result passes
// TriangleMesh::Check.
TriangleMesh ReadMesh(const std::filesystem::path& path,
                      const MeshReadOptions& options = {});

enum class PlyFormat { kBinary, kAscii };

struct MeshWriteOptions {
  // Binary is little-endian.
  PlyFormat ply_format = PlyFormat::kBinary;
};

// Writes .ply or .obj (other extensions: Error). Every file is written
// atomically (temp + rename).
//  - PLY: x y z as double (exact round trip), normals float, colours uchar,
//    faces as uchar count + int indices, UVs as a MeshLab "texcoord" list
//    (float); a texture goes to <stem>_texture.png, named by a
//    "comment TextureFile" line.
//  - OBJ: "v x y z [r g b]" with shortest round-trip decimals, vt, vn; with a
//    texture also <stem>.mtl and <stem>_texture.png next to the OBJ.
void WriteMesh(const std::filesystem::path& path, const TriangleMesh& mesh,
               const MeshWriteOptions& options = {});

}  // namespace diffustereo
