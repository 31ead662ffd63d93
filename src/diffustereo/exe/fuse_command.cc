// fuse: refined (or ground-truth) depth maps + the coarse mesh -> a mesh.
#include <fmt/format.h>

#include <chrono>
#include <iostream>
#include <memory>

#include "diffustereo/coarse/coarse_stage.h"
#include "diffustereo/exe/commands.h"
#include "diffustereo/fusion/fusion.h"
#include "diffustereo/io/image.h"
#include "diffustereo/io/mesh_io.h"
#include "diffustereo/stereo/stereo_stage.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/log.h"

namespace diffustereo {

void RegisterFuseCommand(CLI::App& app) {
  struct Options {
    std::string capture, workdir, out, source = "classical";
    FuseOptions fuse;
  };
  auto o = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand("fuse",
                                     "Fuse the views' depth maps and the "
                                     "coarse mesh into one watertight mesh");
  cmd->add_option("capture", o->capture, "Capture directory")->required();
  cmd->add_option("workdir", o->workdir, "Work directory (coarse + stereo)")
      ->required();
  cmd->add_option("-o,--output", o->out, "Mesh to write (.ply)")->required();
  cmd->add_option(
         "--depth", o->source,
         "Depth maps: a stereo method's output (diffusion, nodiff, costnet, "
         "classical, coarse) or 'gt' (the capture's ground truth)")
      ->capture_default_str();
  cmd->add_option("--poisson-depth", o->fuse.poisson_depth,
                  "Poisson octree depth (0 = from the image size)")
      ->capture_default_str();
  cmd->add_option("--voxel", o->fuse.voxel_m,
                  "Points are averaged on a grid of this size (m) before "
                  "Poisson; 0 = every point")
      ->capture_default_str();
  cmd->add_flag(
      "--no-icp", [o](int64_t) { o->fuse.icp = false; },
      "Skip the non-rigid ICP between views");
  cmd->add_option("--icp-iterations", o->fuse.icp_options.iterations,
                  "Non-rigid ICP iterations")
      ->capture_default_str();
  cmd->add_option("--icp-coarse-weight", o->fuse.icp_options.coarse_weight,
                  "Weight of the pull towards the coarse mesh")
      ->capture_default_str();
  cmd->add_option("--icp-damping", o->fuse.icp_options.damping,
                  "Weight of the pull towards zero displacement")
      ->capture_default_str();
  cmd->add_option("--icp-smoothness", o->fuse.icp_options.smoothness,
                  "Weight of the smoothness between neighbouring nodes")
      ->capture_default_str();
  cmd->add_option("--erode", o->fuse.points.erode_px,
                  "Depth border erosion (pixels)")
      ->capture_default_str();
  cmd->callback([o] {
    const auto start = std::chrono::steady_clock::now();
    Capture capture = ReadCapture(o->capture);
    // The work directory's depths obey its rig (refined or given); the
    // ground truth's, the capture's.
    if (o->source != "gt")
      UseRefinedRig(RefinedCamerasPath(o->workdir), &capture);
    const Rig rig = capture.UndistortedRig();
    const ViewInputs in = LoadViewInputs(
        capture, o->source == "gt"
                     ? std::filesystem::path()
                     : StereoDir(o->workdir, ParseStereoMethod(o->source)));
    const auto coarse_path = std::filesystem::path(o->workdir) / "coarse.ply";
    const TriangleMesh coarse = std::filesystem::exists(coarse_path)
                                    ? ReadMesh(coarse_path)
                                    : TriangleMesh{};
    if (coarse.NumFaces() == 0)
      LogWarning("{}: no coarse mesh; unseen surfaces are left to Poisson",
                 coarse_path.string());
    const TriangleMesh mesh =
        FuseViews(rig.cameras, in.depths, in.confidences, in.images, coarse,
                  o->fuse, [](const std::string& s) { LogInfo("  {}", s); });
    WriteMesh(o->out, mesh);
    std::cout << fmt::format(
        "{}: {} vertices, {} faces from {} depth maps ({:.1f} s)\n", o->out,
        mesh.NumVertices(), mesh.NumFaces(), rig.cameras.size() - in.missing,
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
            .count());
  });
}

}  // namespace diffustereo
