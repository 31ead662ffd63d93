// The texture stage over a capture: optional decimation, TextureMesh with
// the chosen views, and the files (texture_mesh.h) plus a summary:
//
//   OUT/mesh_textured.obj, mesh_textured.mtl, mesh_textured_texture.png
//   OUT/mesh.glb           the same, binary glTF with the atlas embedded
//   OUT/texture.json       faces, views, charts, atlas, seam step, seconds
//
// Used by `diffustereo texture` and by `reconstruct --texture`.
#pragma once

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "diffustereo/geometry/mesh.h"
#include "diffustereo/io/capture.h"
#include "diffustereo/texture/texture_mesh.h"

namespace diffustereo {

struct TextureStageOptions {
  TextureOptions texture;
  // Decimate to about this many faces first (quadric edge collapse);
  // 0 = texture the mesh as it is.
  int target_faces = 0;
  std::vector<std::string> views;  // texture from these only (empty: all)
  std::vector<std::string> exclude_views;  // ... minus these (held-out views)
  void Check() const;
  // What changes the output (texture.json's "options"): a stage whose
  // summary holds other options must run again.
  nlohmann::json ToJson() const;
};

struct TextureStageResult {
  TexturedMeshPaths paths;
  std::filesystem::path summary_path;  // texture.json
  int faces = 0, textured_faces = 0, charts = 0, views = 0;
  int atlas_width = 0, atlas_height = 0;
  double texels_per_pixel = 1;
  double seam_step = 0;  // SeamColorStep, 8-bit levels
  double seconds = 0;    // the whole stage, loading and writing included
};

// Textures `mesh` from `capture` and writes the files into `out`; every
// check (the mesh, views, images, atlas size) runs before the first file is
// written. `mesh_name` names the mesh in errors (its file, say).
TextureStageResult RunTexture(const Capture& capture, const TriangleMesh& mesh,
                              const std::filesystem::path& out,
                              const TextureStageOptions& options,
                              const std::string& mesh_name = "texture: mesh");

}  // namespace diffustereo
