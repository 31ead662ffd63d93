#include "diffustereo/texture/texture_stage.h"

#include <fmt/format.h>

#include <chrono>
#include <nlohmann/json.hpp>

#include "diffustereo/texture/decimate.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/log.h"

namespace diffustereo {

void TextureStageOptions::Check() const {
  texture.Check();
  if (target_faces != 0 && target_faces < 4)
    Fail("texture: --texture-faces must be 0 (keep) or >= 4, got {}",
         target_faces);
}

nlohmann::json TextureStageOptions::ToJson() const {
  return {{"atlas_size", texture.atlas_size},
          {"padding_texels", texture.padding_texels},
          {"min_texels_per_pixel", texture.min_texels_per_pixel},
          {"level_colors", texture.level_colors},
          {"smoothness", texture.selection.smoothness},
          {"target_faces", target_faces},
          {"views", views},
          {"exclude_views", exclude_views}};
}

TextureStageResult RunTexture(const Capture& capture, const TriangleMesh& mesh,
                              const std::filesystem::path& out,
                              const TextureStageOptions& options,
                              const std::string& mesh_name) {
  options.Check();
  mesh.Check(mesh_name);
  if (mesh.NumFaces() == 0) Fail("{}: the mesh has no faces", mesh_name);
  const auto start = std::chrono::steady_clock::now();
  RequireWritableDirectory(out);
  auto progress = [&](const std::string& s) {
    if (options.texture.progress) options.texture.progress(s);
  };
  const std::vector<TextureView> views =
      LoadTextureViews(capture, options.views, options.exclude_views);
  TriangleMesh input = mesh;
  if (options.target_faces > 0 && mesh.NumFaces() > options.target_faces) {
    progress(fmt::format("decimating {} faces to {}", mesh.NumFaces(),
                         options.target_faces));
    input = DecimateMesh(mesh, options.target_faces);
  }
  const TexturedMesh textured = TextureMesh(views, input, options.texture);

  TextureStageResult result;
  result.faces = textured.mesh.NumFaces();
  result.textured_faces = textured.NumTextured();
  result.charts = textured.num_charts;
  result.views = static_cast<int>(views.size());
  result.atlas_width = textured.mesh.texture.cols;
  result.atlas_height = textured.mesh.texture.rows;
  result.texels_per_pixel = textured.texels_per_pixel;
  result.seam_step = SeamColorStep(textured);
  nlohmann::json summary = {
      {"faces", result.faces},
      {"input_faces", mesh.NumFaces()},
      {"textured_faces", result.textured_faces},
      {"untextured_patches", textured.num_untextured_patches},
      {"charts", result.charts},
      {"views", textured.view_names},
      {"atlas", {result.atlas_width, result.atlas_height}},
      {"texels_per_pixel", result.texels_per_pixel},
      {"options", options.ToJson()},
      {"seam_step_levels", result.seam_step}};
  for (const auto& [name, s] : textured.seconds) summary["seconds"][name] = s;

  result.paths = WriteTexturedMesh(textured, out);
  result.summary_path = out / "texture.json";
  result.seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count();
  summary["seconds"]["total"] = result.seconds;
  WriteFileAtomic(result.summary_path, summary.dump(2) + "\n");
  return result;
}

}  // namespace diffustereo
