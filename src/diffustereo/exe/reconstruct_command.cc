// reconstruct: coarse -> diffusion stereo -> fusion -> report, one command.
#include <fmt/format.h>

#include <iostream>
#include <memory>

#include "diffustereo/exe/commands.h"
#include "diffustereo/pipeline/reconstruct.h"

namespace diffustereo {

void PrintReconstructSummary(const ReconstructResult& r) {
  std::cout << "\nstage      seconds\n";
  for (const StageTiming& t : r.stages)
    std::cout << fmt::format(
        "{:<9} {:>8.1f}{}\n", t.name, t.seconds,
        t.skipped ? "  (skipped now: already done; time when it ran)" : "");
  std::cout << fmt::format("peak memory {:.0f} MiB\n", r.peak_memory_mib);
  if (r.mesh_metrics && r.coarse_metrics) {
    std::cout << "\nmesh                 Chamfer    P2S    S2P   <1mm   <2mm   "
                 "<5mm\n";
    std::vector<std::pair<const char*, MeshMetrics>> rows;
    if (r.hull_metrics) rows.emplace_back("visual hull", *r.hull_metrics);
    rows.emplace_back(r.hull_metrics ? "coarse (matching)" : "coarse",
                      *r.coarse_metrics);
    rows.emplace_back("final", *r.mesh_metrics);
    for (const auto& [name, m] : rows)
      std::cout << fmt::format(
          "{:<20} {:>7.2f} {:>6.2f} {:>6.2f} {:>5.1f}% {:>5.1f}% {:>5.1f}%\n",
          name, m.chamfer_mm, m.p2s_mm, m.s2p_mm, m.within_1mm, m.within_2mm,
          m.within_5mm);
  }
  std::cout << fmt::format("\nmesh:   {}\n", r.mesh_path.string());
  if (!r.textured_path.empty())
    std::cout << fmt::format("textured: {}\n", r.textured_path.string());
  if (!r.report_path.empty())
    std::cout << fmt::format("report: {}\n", r.report_path.string());
}

void AddReconstructOptions(CLI::App* cmd, ReconstructCliOptions& o) {
  cmd->add_option("--method", o.method,
                  "Stereo: classical | diffusion | nodiff | costnet | coarse")
      ->capture_default_str();
  cmd->add_option("--min-confidence", o.reconstruct.min_confidence,
                  "costnet: pixels whose label holds less probability keep "
                  "the coarse depth")
      ->capture_default_str();
  cmd->add_option("--model", o.reconstruct.model_path,
                  "Stereo model (default: the bundled models/<method>.dsm)");
  cmd->add_option("--steps", o.reconstruct.steps, "Reverse diffusion steps")
      ->capture_default_str();
  AddPhotoGateOptions(cmd, &o.reconstruct.photo_gate, &o.reconstruct.gate);
  cmd->add_option("--coarse", o.reconstruct.coarse_mesh,
                  "Coarse mesh to start from instead of the coarse stage's");
  cmd->add_option("--coarse-method", o.coarse_method,
                  "Coarse stage: mvs (matching inside the visual hull) | hull")
      ->capture_default_str();
  cmd->add_flag("!--no-body-prior", o.reconstruct.body_prior,
                "Coarse stage: no body model fit (the visual hull completes "
                "what no view matched)");
  cmd->add_flag("!--no-refine-rig", o.reconstruct.refine_rig,
                "Coarse stage: keep the given camera poses (no refinement from "
                "the images)");
  cmd->add_flag("--refine-intrinsics", o.reconstruct.refine_intrinsics,
                "Coarse stage: refine each camera's focal length and principal "
                "point too");
  cmd->add_flag("--force", o.reconstruct.force, "Re-run finished stages");
  cmd->add_option("--background", o.background,
                  "Clean plates (<camera>.png): make the masks first when the "
                  "capture has none");
  cmd->add_flag("--chroma", o.reconstruct.masks.chroma,
                "Green screen: make the masks by chroma key when the capture "
                "has none");
  cmd->add_flag(
      "--no-icp", [&o](int64_t) { o.reconstruct.fuse.icp = false; },
      "Fuse without non-rigid ICP");
  cmd->add_option("--poisson-depth", o.reconstruct.fuse.poisson_depth,
                  "Poisson octree depth (0 = from the image size)")
      ->capture_default_str();
  cmd->add_flag(
      "--no-report", [&o](int64_t) { o.reconstruct.report = false; },
      "Skip report.html");
  cmd->add_flag("--texture", o.reconstruct.texture,
                "Also texture the final mesh: mesh_textured.obj (+ .mtl, "
                "_texture.png) and mesh.glb");
  cmd->add_option("--atlas", o.reconstruct.texture_options.texture.atlas_size,
                  "--texture: largest atlas side in texels (16..8192)")
      ->capture_default_str();
  cmd->add_option("--texture-faces", o.reconstruct.texture_options.target_faces,
                  "--texture: decimate to about this many faces first (0 = "
                  "keep)")
      ->capture_default_str();
  cmd->add_option("--texture-exclude-views",
                  o.reconstruct.texture_options.exclude_views,
                  "--texture: leave these cameras out (comma-separated)")
      ->delimiter(',');
  cmd->add_option("--eval-samples", o.reconstruct.eval.samples,
                  "Surface samples per mesh for the evaluation against GT")
      ->capture_default_str();
}

void ReconstructCliOptions::Finish() {
  reconstruct.method = ParseStereoMethod(method);
  reconstruct.coarse_method = ParseCoarseMethod(coarse_method);
  reconstruct.masks.background_dir = background;
}

void RegisterReconstructCommand(CLI::App& app) {
  auto o = std::make_shared<ReconstructCliOptions>();
  CLI::App* cmd = app.add_subcommand(
      "reconstruct",
      "Photos to mesh: coarse, diffusion stereo, fusion, evaluation, report");
  cmd->add_option("capture", o->capture, "Capture directory")->required();
  cmd->add_option("-o,--output", o->out, "Output directory")->required();
  AddReconstructOptions(cmd, *o);
  cmd->callback([o] {
    o->Finish();
    PrintReconstructSummary(Reconstruct(o->capture, o->out, o->reconstruct));
  });
}

}  // namespace diffustereo
