// texture: a mesh + the capture's photos -> a textured mesh (OBJ+MTL+PNG,
// GLB); eval-texture: PSNR of meshes rendered into (held-out) views.
#include <fmt/format.h>

#include <filesystem>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>

#include "diffustereo/exe/commands.h"
#include "diffustereo/io/capture.h"
#include "diffustereo/io/image.h"
#include "diffustereo/io/mesh_io.h"
#include "diffustereo/texture/decimate.h"
#include "diffustereo/texture/texture_eval.h"
#include "diffustereo/texture/texture_stage.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/log.h"

namespace diffustereo {

void AddTextureOptions(CLI::App* cmd, TextureStageOptions& o) {
  cmd->add_option("--atlas", o.texture.atlas_size,
                  "Largest atlas side in texels (16..8192; the smallest power "
                  "of two up to it that holds the charts is used)")
      ->capture_default_str();
  cmd->add_option("--texture-faces", o.target_faces,
                  "Decimate the mesh to about this many faces first (quadric "
                  "edge collapse; 0 = keep it)")
      ->capture_default_str();
  cmd->add_option("--views", o.views,
                  "Texture from these cameras only (comma-separated names)")
      ->delimiter(',');
  cmd->add_option("--exclude-views", o.exclude_views,
                  "Leave these cameras out (held-out views)")
      ->delimiter(',');
  cmd->add_option("--padding", o.texture.padding_texels,
                  "Texels of padding around each chart")
      ->capture_default_str();
  cmd->add_option("--min-density", o.texture.min_texels_per_pixel,
                  "When the charts do not fit the atlas: lowest texel density "
                  "(texels per photo pixel) to fall back to before failing")
      ->capture_default_str();
  cmd->add_option("--smoothness", o.texture.selection.smoothness,
                  "Potts weight of a seam between views (data costs in 0..1)")
      ->capture_default_str();
  cmd->add_flag(
      "--no-level", [&o](int64_t) { o.texture.level_colors = false; },
      "No colour levelling across seams");
}

void PrintTextureSummary(const TextureStageResult& r) {
  std::cout << fmt::format(
      "textured {} of {} faces from {} views: {} charts, atlas {}x{} at {:.2f} "
      "texels per pixel, seam step {:.1f} levels ({:.1f} s)\n",
      r.textured_faces, r.faces, r.views, r.charts, r.atlas_width,
      r.atlas_height, r.texels_per_pixel, r.seam_step, r.seconds);
  std::cout << fmt::format("obj: {}\nglb: {}\n", r.paths.obj.string(),
                           r.paths.glb.string());
}

namespace {

void RegisterTexture(CLI::App& app) {
  struct Options {
    std::string capture, mesh, out;
    TextureStageOptions stage;
  };
  auto o = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand(
      "texture",
      "Texture a mesh from the capture's photos: OUT/mesh_textured.obj (+ "
      ".mtl, _texture.png), OUT/mesh.glb, OUT/texture.json");
  cmd->add_option("capture", o->capture, "Capture directory")->required();
  cmd->add_option("mesh", o->mesh, "Mesh in the capture's world frame")
      ->required();
  cmd->add_option("-o,--output", o->out, "Output directory")->required();
  AddTextureOptions(cmd, o->stage);
  cmd->callback([o] {
    o->stage.Check();
    const Capture capture = ReadCapture(o->capture);
    const TriangleMesh mesh = ReadMesh(o->mesh);
    o->stage.texture.progress = [](const std::string& s) {
      LogInfo("  {}", s);
    };
    PrintTextureSummary(RunTexture(capture, mesh, o->out, o->stage));
  });
}

void RegisterEvalTexture(CLI::App& app) {
  struct Options {
    std::string capture, json, renders;
    std::vector<std::string> meshes, views;
    int supersample = 2, decimate = 0;
    bool recolor = false;
  };
  auto o = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand(
      "eval-texture",
      "Render meshes (texture or vertex colours, unlit) into views and print "
      "the PSNR against their photos inside the mask");
  cmd->add_option("capture", o->capture, "Capture directory")->required();
  cmd->add_option("meshes", o->meshes, "Meshes to compare")->required();
  cmd->add_option("--views", o->views,
                  "Cameras to render into (comma-separated; e.g. the held-out "
                  "extra20,extra30)")
      ->delimiter(',')
      ->required();
  cmd->add_option("--json", o->json, "Also write the table as JSON");
  cmd->add_option("--renders", o->renders,
                  "Write each render as DIR/<mesh stem>_<view>.png");
  cmd->add_option("--supersample", o->supersample, "Samples per pixel side")
      ->capture_default_str();
  cmd->add_option("--decimate", o->decimate,
                  "Decimate the vertex-coloured meshes to about this many "
                  "faces first (the baseline of a decimated textured mesh)")
      ->capture_default_str();
  cmd->add_flag("--recolor", o->recolor,
                "Give the vertex-coloured meshes new vertex colours from the "
                "photos of every camera but --views (after --decimate)");
  cmd->callback([o] {
    const Capture capture = ReadCapture(o->capture);
    const Rig rig = capture.UndistortedRig();
    std::vector<TextureView> paint;
    if (o->recolor) paint = LoadTextureViews(capture, {}, o->views);
    std::vector<int> indices;
    for (const std::string& name : o->views) {
      int found = -1;
      for (size_t i = 0; i < rig.cameras.size(); ++i)
        if (rig.cameras[i].name == name) found = static_cast<int>(i);
      if (found < 0)
        Fail("capture {}: no camera named '{}'", capture.dir.string(), name);
      indices.push_back(found);
    }
    if (!o->renders.empty()) RequireWritableDirectory(o->renders);
    nlohmann::json table = nlohmann::json::array();
    std::cout << fmt::format("{:<40} {:>10} {:>9}\n", "mesh", "view",
                             "PSNR dB");
    for (const std::string& path : o->meshes) {
      TriangleMesh mesh = ReadMesh(path);
      const bool colored = mesh.HasColors();
      if (o->decimate > 0 && colored) mesh = DecimateMesh(mesh, o->decimate);
      if (o->recolor && colored) mesh = ColorVerticesFromViews(paint, mesh);
      std::string label = path;
      if (colored && o->decimate > 0)
        label += fmt::format(" ({} faces)", mesh.NumFaces());
      if (colored && o->recolor) label += " (recoloured)";
      double sum = 0;
      for (int i : indices) {
        const Camera& cam = rig.cameras[i];
        const cv::Mat render = RenderMeshColors(mesh, cam, o->supersample);
        const double psnr =
            MaskedPsnr(render, capture.LoadImage(i), capture.LoadMask(i));
        sum += psnr;
        std::cout << fmt::format("{:<40} {:>10} {:>9.2f}\n", label, cam.name,
                                 psnr);
        table.push_back({{"mesh", path},
                         {"faces", mesh.NumFaces()},
                         {"textured", !colored},
                         {"recolored", colored && o->recolor},
                         {"view", cam.name},
                         {"psnr_db", psnr}});
        if (!o->renders.empty())
          WriteImageAtomic(std::filesystem::path(o->renders) /
                               (std::filesystem::path(path).stem().string() +
                                "_" + cam.name + ".png"),
                           render);
      }
      std::cout << fmt::format("{:<40} {:>10} {:>9.2f}\n", label, "mean",
                               sum / indices.size());
    }
    if (!o->json.empty()) WriteFileAtomic(o->json, table.dump(2) + "\n");
  });
}

}  // namespace

void RegisterTextureCommands(CLI::App& app) {
  RegisterTexture(app);
  RegisterEvalTexture(app);
}

}  // namespace diffustereo
