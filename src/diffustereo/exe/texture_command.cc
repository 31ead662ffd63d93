// texture: a mesh + the capture's photos -> a textured mesh (OBJ+MTL+PNG,
// GLB); eval-texture: PSNR of meshes rendered into (held-out) views.
#include <fmt/format.h>

#include <filesystem>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <utility>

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
    std::string capture, mesh, out, cameras;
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
  cmd->add_option("--cameras", o->cameras,
                  "Undistorted cameras the mesh was reconstructed with, "
                  "instead of the capture's (e.g. OUT/work/"
                  "cameras_refined.json)");
  cmd->callback([o] {
    o->stage.Check();
    Capture capture = ReadCapture(o->capture);
    if (!o->cameras.empty()) {
      RequireFile(o->cameras, "cameras");
      UseRefinedRig(o->cameras, &capture);
    } else {
      // A reconstruct output made with a refined rig: its mesh follows that
      // rig, and the capture's would paint it a few pixels off.
      const fs::path beside =
          fs::path(o->mesh).parent_path() / "cameras_refined.json";
      if (fs::exists(beside))
        LogWarning(
            "{1} is next to {0}: the mesh was made with that refined rig; "
            "texturing with the capture's cameras (pass --cameras {1} to use "
            "it)",
            o->mesh, beside.string());
    }
    const TriangleMesh mesh = ReadMesh(o->mesh);
    o->stage.texture.progress = [](const std::string& s) {
      LogInfo("  {}", s);
    };
    PrintTextureSummary(RunTexture(capture, mesh, o->out, o->stage, o->mesh));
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
                  "Write each render as DIR/<i>_<mesh stem>_<view>.png (i: the "
                  "mesh's position in the list, from 0)");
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
    // Everything is read and checked before anything is rendered or
    // written, so a bad input fails with no output.
    struct Input {
      std::string path, label;
      TriangleMesh mesh;
      bool textured = false, recolored = false;
    };
    std::vector<Input> inputs;
    for (const std::string& path : o->meshes) {
      Input in;
      in.path = in.label = path;
      in.mesh = ReadMesh(path);
      in.mesh.Check(path);
      if (in.mesh.NumFaces() == 0) Fail("{}: the mesh has no faces", path);
      in.textured = in.mesh.HasUvs() && !in.mesh.texture.empty();
      if (o->decimate > 0 && !in.textured) {
        in.mesh = DecimateMesh(in.mesh, o->decimate);
        in.label += fmt::format(" ({} faces)", in.mesh.NumFaces());
      }
      in.recolored = o->recolor && !in.textured;
      inputs.push_back(std::move(in));
    }
    std::vector<cv::Mat> images, masks;
    for (int i : indices) {
      const Camera& cam = rig.cameras[i];
      images.push_back(capture.LoadImage(i));
      masks.push_back(capture.LoadMask(i));
      const cv::Mat& image = images.back();
      const cv::Mat& mask = masks.back();
      if (image.type() != CV_8UC3 || image.cols != cam.width ||
          image.rows != cam.height)
        Fail("capture {}: the image of '{}' is not BGR8 of {}x{}",
             capture.dir.string(), cam.name, cam.width, cam.height);
      if (!mask.empty() &&
          (mask.type() != CV_8U || mask.size() != image.size()))
        Fail("capture {}: the mask of '{}' is not 8-bit of {}x{}",
             capture.dir.string(), cam.name, cam.width, cam.height);
      if (!mask.empty() && cv::countNonZero(mask) == 0)
        Fail("capture {}: the mask of '{}' is empty", capture.dir.string(),
             cam.name);
    }
    for (Input& in : inputs)
      if (in.recolored) {
        in.mesh = ColorVerticesFromViews(paint, in.mesh);
        in.label += " (recoloured)";
      }
    nlohmann::json table = nlohmann::json::array();
    std::cout << fmt::format("{:<40} {:>10} {:>9}\n", "mesh", "view",
                             "PSNR dB");
    std::vector<std::pair<std::filesystem::path, cv::Mat>> renders;
    for (size_t m = 0; m < inputs.size(); ++m) {
      const Input& in = inputs[m];
      double sum = 0;
      for (size_t k = 0; k < indices.size(); ++k) {
        const Camera& cam = rig.cameras[indices[k]];
        cv::Mat render = RenderMeshColors(in.mesh, cam, o->supersample);
        const double psnr = MaskedPsnr(render, images[k], masks[k]);
        sum += psnr;
        std::cout << fmt::format("{:<40} {:>10} {:>9.2f}\n", in.label, cam.name,
                                 psnr);
        table.push_back({{"mesh", in.path},
                         {"faces", in.mesh.NumFaces()},
                         {"textured", in.textured},
                         {"recolored", in.recolored},
                         {"view", cam.name},
                         {"psnr_db", psnr}});
        // The mesh's index in the name: meshes may share a stem.
        if (!o->renders.empty())
          renders.emplace_back(
              std::filesystem::path(o->renders) /
                  fmt::format("{}_{}_{}.png", m,
                              std::filesystem::path(in.path).stem().string(),
                              cam.name),
              std::move(render));
      }
      std::cout << fmt::format("{:<40} {:>10} {:>9.2f}\n", in.label, "mean",
                               sum / indices.size());
    }
    for (const auto& [file, render] : renders) WriteImageAtomic(file, render);
    if (!o->json.empty()) WriteFileAtomic(o->json, table.dump(2) + "\n");
  });
}

}  // namespace

void RegisterTextureCommands(CLI::App& app) {
  RegisterTexture(app);
  RegisterEvalTexture(app);
}

}  // namespace diffustereo
