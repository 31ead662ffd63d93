// Texturing: a mesh + calibrated photos -> the mesh with UVs and one atlas
// image (Waechter et al., ECCV 2014, "Let There Be Color!"):
//  1. per-face view selection (view_selection.h: highest resolution,
//     frontal, unoccluded, inside the mask; Potts smoothness);
//  2. charts = connected faces of one view, UVs from the projection into it;
//  3. global colour levelling across seams (seam_leveling.h);
//  4. charts packed into one atlas (atlas.h), borders dilated into the
//     padding so that bilinear filtering does not bleed.
// Faces no view sees are flagged untextured and get one flat colour per
// patch, the mean of the textured faces around it (grey if there are none).
#pragma once

#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "diffustereo/geometry/mesh.h"
#include "diffustereo/io/capture.h"
#include "diffustereo/texture/seam_leveling.h"
#include "diffustereo/texture/view_selection.h"

namespace diffustereo {

struct TextureOptions {
  ViewSelectionOptions selection;
  LevelingOptions leveling;
  bool level_colors = true;  // the seam levelling (off: raw photo colours)
  // Largest atlas side in texels (square; the smallest power of two up to it
  // that holds the charts at the photos' resolution is used).
  int atlas_size = 4096;
  int padding_texels = 3;  // around each chart (bilinear filtering, mipmaps)
  // When the charts do not fit `atlas_size`, the texel density is lowered
  // down to this many texels per photo pixel; below it, an Error.
  double min_texels_per_pixel = 0.5;
  int num_threads = 0;                               // 0 = all cores
  std::function<void(const std::string&)> progress;  // step lines
  void Check() const;  // Error on a value out of range (atlas 16..8192)
};

struct TexturedMesh {
  // The input geometry with uvs (#T x 2, in [0, 1], v up as in OBJ),
  // face_uvs (#F x 3) and texture (the atlas, BGR8); no vertex colours.
  TriangleMesh mesh;
  std::vector<int> face_view;  // #F: index into the views, -1 = untextured
  std::vector<std::string> view_names;  // the views' camera names
  int num_charts = 0;                   // textured charts
  int num_untextured_patches = 0;
  double texels_per_pixel = 1;
  // Seconds per step: "visibility", "selection", "leveling", "atlas".
  std::vector<std::pair<std::string, double>> seconds;
  int NumTextured() const;
};

// Textures `mesh` (world frame, metres) from `views`. Throws Error if the
// mesh has no faces, there are no views, an image or mask does not match its
// camera, no view sees any face, or the charts do not fit the atlas.
TexturedMesh TextureMesh(const std::vector<TextureView>& views,
                         const TriangleMesh& mesh,
                         const TextureOptions& options);

// The capture's undistorted views: those named in `use` (all when empty),
// minus those in `exclude`. Throws Error naming the capture and the camera
// for an unknown name, a camera without an image, or no view left. A camera
// without a mask paints wherever it sees (with a warning).
std::vector<TextureView> LoadTextureViews(
    const Capture& capture, const std::vector<std::string>& use = {},
    const std::vector<std::string>& exclude = {});

// Mean absolute colour step (8-bit levels, over B, G, R) across the seams
// between charts: the atlas sampled on both sides at 3 points of every edge
// shared by faces of different textured charts; 0 when there is no seam.
double SeamColorStep(const TexturedMesh& textured);

// Files of a textured mesh in `dir`: mesh_textured.obj, mesh_textured.mtl,
// mesh_textured_texture.png (the atlas) and mesh.glb (the same, binary glTF
// 2.0 with the atlas embedded). Each is written atomically, all after every
// check passed.
struct TexturedMeshPaths {
  std::filesystem::path obj, mtl, png, glb;
};
TexturedMeshPaths TexturedMeshFiles(const std::filesystem::path& dir);
TexturedMeshPaths WriteTexturedMesh(const TexturedMesh& textured,
                                    const std::filesystem::path& dir);

}  // namespace diffustereo
