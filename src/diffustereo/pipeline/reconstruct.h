// The whole method on one capture: coarse -> diffusion stereo -> fusion,
// then the evaluation (where the capture has ground truth) and the report.
//
// OUT layout:
//   mesh.ply               the final watertight mesh (world frame, metres)
//   coarse.ply             the coarse mesh
//   hull.ply               the visual hull it refined (method mvs)
//   depth/<view>.tiff      refined depth (camera-z metres, 0 = none)
//   confidence/<view>.tiff its confidence in [0, 1]
//   metrics.json           mesh metrics of coarse and final (with gt/mesh.ply)
//   timings.json           seconds per stage, peak memory
//   report.html, report/   the report (opens offline)
//   mesh_textured.obj/.mtl/_texture.png, mesh.glb, texture.json
//                          with `texture`: the mesh textured (texture_stage.h)
//   work/                  the stages' working files (coarse depths,
//                          matches, stereo/<method>/; no pair maps)
// A stage whose outputs exist is skipped unless `force`; a stage that runs
// makes every later stage run too.
#pragma once

#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "diffustereo/coarse/coarse_stage.h"
#include "diffustereo/eval/mesh_metrics.h"
#include "diffustereo/fusion/fusion.h"
#include "diffustereo/segment/capture_masks.h"
#include "diffustereo/stereo/inference.h"
#include "diffustereo/stereo/photo_gate.h"
#include "diffustereo/stereo/stereo_method.h"
#include "diffustereo/texture/texture_stage.h"

namespace diffustereo {

struct ReconstructOptions {
  // classical: the lowest final Chamfer on the validation people (README);
  // diffusion (the paper's network, the bundled model), nodiff or coarse.
  StereoMethod method = StereoMethod::kClassical;
  std::string model_path;  // "" = the bundled models/<method>.dsm
  int steps = 10;          // reverse diffusion steps
  double min_confidence = InferenceOptions().min_confidence;  // costnet
  bool photo_gate = true;  // see StereoStageOptions
  PhotoGateOptions gate;
  std::string coarse_mesh;  // use this coarse mesh instead of the hull
  CoarseMethod coarse_method = CoarseMethod::kMvs;
  bool body_prior = true;  // CoarseOptions::body
  // CoarseOptions::refine_rig and refinement.refine_intrinsics.
  bool refine_rig = true, refine_intrinsics = false;
  bool force = false;  // re-run finished stages
  bool report = true;
  FuseOptions fuse;
  // Texture the final mesh (off by default: 6 s at 8 x 512^2 on 400 k faces,
  // and the report, tests and batch runs do not need it).
  bool texture = false;
  TextureStageOptions texture_options;
  VisualHullOptions hull;
  MeshEvalOptions eval;  // against CAPTURE/gt/mesh.ply, when it exists
  // When enabled and the capture has no masks: make them first (`masks`).
  CaptureMasksOptions masks;
  int num_threads = 0;
  // Replaces the progress line on stderr: the stage and its detail, and the
  // fraction of the stage done (< 0: unknown). Called on the calling thread.
  std::function<void(const std::string& line, double fraction)> progress;
  void Check() const;
};

struct StageTiming {
  std::string name;
  double seconds = 0;
  bool skipped = false;
};

struct ReconstructResult {
  std::filesystem::path mesh_path, report_path;
  std::filesystem::path textured_path;  // mesh.glb, with `texture`
  std::vector<StageTiming> stages;
  double peak_memory_mib = 0;
  // With GT; hull_metrics when the coarse stage made a hull and refined it.
  std::optional<MeshMetrics> hull_metrics, coarse_metrics, mesh_metrics;
};

ReconstructResult Reconstruct(const std::filesystem::path& capture_dir,
                              const std::filesystem::path& out,
                              const ReconstructOptions& options);
// The same on a capture already read (or held in memory: it then has no
// ground truth, and its masks cannot be made).
ReconstructResult Reconstruct(const Capture& capture,
                              const std::filesystem::path& out,
                              const ReconstructOptions& options);

// Peak resident memory of this process so far (MiB).
double PeakMemoryMiB();

}  // namespace diffustereo
