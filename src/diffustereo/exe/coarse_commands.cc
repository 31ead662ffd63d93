// coarse and eval-mesh.
#include <fmt/format.h>

#include <chrono>
#include <iostream>
#include <memory>

#include "diffustereo/coarse/coarse_stage.h"
#include "diffustereo/eval/mesh_metrics.h"
#include "diffustereo/eval/rig_metrics.h"
#include "diffustereo/exe/commands.h"
#include "diffustereo/geometry/manifold.h"
#include "diffustereo/io/mesh_io.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/log.h"

namespace diffustereo {

namespace {

struct CoarseCommandOptions {
  std::string capture;
  std::string workdir;
  CoarseOptions coarse;
  bool no_maps = false;
  std::string method = "mvs";
};

struct EvalRigCommandOptions {
  std::string estimated, truth, json;
};

struct RepairMeshCommandOptions {
  std::string input, output;
};

std::string TopologyLine(const MeshTopology& t) {
  return fmt::format(
      "{}{} ({} boundary edges, {} non-manifold edges, {} non-manifold "
      "vertices, {} degenerate faces, {} crossing face pairs)",
      t.IsClosedManifold() ? "closed 2-manifold" : "NOT a closed 2-manifold",
      t.IsClosedManifold() && !t.IsWatertight() ? " but self-intersecting" : "",
      t.boundary_edges, t.nonmanifold_edges, t.nonmanifold_vertices,
      t.degenerate_faces, t.self_intersections);
}

struct EvalMeshCommandOptions {
  std::string predicted;
  std::string ground_truth;
  std::string json, error_mesh;
  MeshEvalOptions eval;
};

}  // namespace

void RegisterCoarseCommands(CLI::App& app) {
  auto o = std::make_shared<CoarseCommandOptions>();
  CLI::App* cmd = app.add_subcommand(
      "coarse",
      "Coarse mesh (visual hull or --coarse FILE), coarse depth per "
      "view, and flow / epipolar / visibility maps per neighbour pair");
  cmd->add_option("capture", o->capture, "Capture directory")->required();
  cmd->add_option("-o,--output", o->workdir, "Work directory to write")
      ->required();
  cmd->add_option("--method", o->method,
                  "hull (visual hull) | mvs (matching inside the hull)")
      ->capture_default_str();
  cmd->add_option("--match-scale", o->coarse.mvs.scale,
                  "mvs: matching resolution / image resolution (0 = full "
                  "resolution up to a longest side of 1024 px)")
      ->capture_default_str();
  cmd->add_option("--consistency", o->coarse.mvs.consistency_m,
                  "mvs: depth agreement between views (metres)")
      ->capture_default_str();
  cmd->add_option("--window-radius", o->coarse.mvs.window_radius,
                  "mvs: ZNCC window radius (pixels)")
      ->capture_default_str();
  cmd->add_option("--label-step", o->coarse.mvs.label_step_px,
                  "mvs: epipolar motion per depth label (pixels)")
      ->capture_default_str();
  cmd->add_option("--p1", o->coarse.mvs.sgm.p1, "mvs: SGM small penalty")
      ->capture_default_str();
  cmd->add_option("--p2", o->coarse.mvs.sgm.p2, "mvs: SGM large penalty")
      ->capture_default_str();
  cmd->add_option("--consistency-views", o->coarse.mvs.consistency_views,
                  "mvs: neighbours that must agree with a depth")
      ->capture_default_str();
  cmd->add_option("--speckle", o->coarse.mvs.speckle_px,
                  "mvs: smallest kept depth region (pixels)")
      ->capture_default_str();
  cmd->add_option("--min-texture", o->coarse.mvs.min_texture,
                  "mvs: window standard deviation around its plane fit "
                  "(intensity 0..1) below which a pixel has no evidence")
      ->capture_default_str();
  cmd->add_option("--completion-radius", o->coarse.fuse.completion_radius_m,
                  "mvs: hull points fill only holes wider than this (m)")
      ->capture_default_str();
  cmd->add_flag("!--no-body-prior", o->coarse.body.enabled,
                "mvs: no body model fit (the visual hull completes what no "
                "view matched)");
  cmd->add_option("--body", o->coarse.body.given_body,
                  "mvs: use this body.json (pose and shape, as fit-body "
                  "writes it) instead of fitting the body")
      ->check(CLI::ExistingFile);
  cmd->add_option("--body-gap", o->coarse.body.gap_m,
                  "mvs: clothed-body faces this far from every match "
                  "complete the mesh (m)")
      ->capture_default_str();
  cmd->add_option("--body-hull-beyond", o->coarse.body.hull_beyond_body_m,
                  "mvs, body prior: hull faces still complete where they are "
                  "this far from the clothed body (m)")
      ->capture_default_str();
  cmd->add_flag("!--no-refine-rig", o->coarse.refine_rig,
                "mvs: never refine the camera poses from the images");
  cmd->add_flag("!--refine-sift", o->coarse.refinement_dense,
                "mvs: refine the rig from SIFT matches instead of the dense "
                "matched depth");
  cmd->add_flag("!--no-feature-fallback", o->coarse.feature_fallback,
                "mvs: never start the dense refinement with a round of SIFT "
                "matches, even when the matches connect too few views");
  cmd->add_option("--feature-epipolar", o->coarse.feature_epipolar_px,
                  "mvs: that SIFT round's matches lie within this distance "
                  "of the given epipolar lines (px of the refinement's "
                  "images)")
      ->capture_default_str();
  cmd->add_option("--full-scale-rounds", o->coarse.full_scale_rounds,
                  "mvs: most last rounds at the full scale for a refined rig "
                  "(not when the test scale is the full one)")
      ->capture_default_str();
  cmd->add_option("--full-scale-min-gain", o->coarse.full_scale_min_gain,
                  "mvs: another full-scale round only after one that raised "
                  "the consistent share by this much")
      ->capture_default_str();
  cmd->add_flag("--refine-intrinsics", o->coarse.refinement.refine_intrinsics,
                "mvs: refine each camera's focal length and principal point "
                "too, not only its pose");
  cmd->add_option(
         "--refine-rounds", o->coarse.refine_rounds,
         "mvs: most rounds of refining the rig and matching again at the "
         "test scale, and the first at the full scale")
      ->capture_default_str();
  cmd->add_option("--refine-match-scale", o->coarse.refine_match_scale,
                  "mvs: the rig is tested and refined on matches at this "
                  "fraction of the matching scale (1: at the full scale)")
      ->capture_default_str();
  cmd->add_option("--refine-below", o->coarse.refine_below_share,
                  "mvs: refine the rig when fewer than this share of the "
                  "pixels match consistently (1: always)")
      ->capture_default_str();
  cmd->add_option("--carve-with-raw", o->coarse.carve_with_raw,
                  "mvs: unconfirmed matches carve the hull")
      ->capture_default_str();
  cmd->add_option("--speckle-range", o->coarse.mvs.speckle_range_m,
                  "mvs: depth step that separates speckle regions (m)")
      ->capture_default_str();
  cmd->add_option("--completion-hole", o->coarse.completion_hole_m,
                  "mvs: hull faces this far from every match complete the "
                  "mesh (m)")
      ->capture_default_str();
  cmd->add_option("--completion-min-cos", o->coarse.completion_min_cos,
                  "mvs: a view sees a hull face at cos(angle) above this")
      ->capture_default_str();
  cmd->add_option("--completion-min-views", o->coarse.completion_min_views,
                  "mvs: hull faces fewer views see complete the mesh")
      ->capture_default_str();
  cmd->add_option("--min-consistent-share", o->coarse.min_consistent_share,
                  "mvs: below this share of consistent pixels the coarse mesh "
                  "is the visual hull")
      ->capture_default_str();
  cmd->add_option("--max-cost", o->coarse.mvs.max_match_cost,
                  "mvs: largest accepted 1 - ZNCC at the winner")
      ->capture_default_str();
  cmd->add_option("--coarse-poisson-depth", o->coarse.fuse.poisson_depth,
                  "mvs: Poisson depth of the coarse mesh (0 = from the "
                  "matching resolution)")
      ->capture_default_str();
  cmd->add_option("--voxel", o->coarse.hull.voxel_m,
                  "Voxel size (metres; coarser, at half a pixel footprint, "
                  "on captures under about 400 pixels)")
      ->capture_default_str();
  cmd->add_option("--tolerance-px", o->coarse.hull.tolerance_px,
                  "Silhouette tolerance (pixels)")
      ->capture_default_str();
  cmd->add_option("--disagree", o->coarse.hull.allowed_disagreeing_views,
                  "Views that may disagree at a kept point")
      ->capture_default_str();
  cmd->add_option("--smooth", o->coarse.hull.smoothing_iterations,
                  "Taubin smoothing iterations")
      ->capture_default_str();
  cmd->add_option("--coarse", o->coarse.coarse_mesh,
                  "Use this coarse mesh (world frame, metres) instead of the "
                  "visual hull");
  cmd->add_option("--beta", o->coarse.beta_m,
                  "Depth step for the epipolar direction (metres)")
      ->capture_default_str();
  cmd->add_option("--visibility-tolerance", o->coarse.visibility_tolerance_m,
                  "Depth agreement for visibility (metres)")
      ->capture_default_str();
  cmd->add_flag("--no-maps", o->no_maps, "Skip the per-pair maps");
  cmd->callback([o] {
    o->coarse.write_pair_maps = !o->no_maps;
    o->coarse.method = ParseCoarseMethod(o->method);
    o->coarse.progress = [](const std::string& s) { LogInfo("  {}", s); };
    const Capture capture = ReadCapture(o->capture);
    const CoarseResult r = RunCoarse(capture, o->workdir, o->coarse);
    std::cout << fmt::format(
        "{}: coarse mesh {} faces (hull {:.1f} s, matching {:.1f} s, meshing "
        "{:.1f} s), {} pairs ({:.1f} s)\n",
        o->workdir, r.mesh.NumFaces(), r.hull_seconds, r.match_seconds,
        r.mesh_seconds, r.pairs.size(), r.maps_seconds);
  });

  auto e = std::make_shared<EvalMeshCommandOptions>();
  CLI::App* eval = app.add_subcommand(
      "eval-mesh",
      "Chamfer, P2S (mm) and % of predicted points within 1/2/5 mm "
      "of the ground truth");
  eval->add_option("predicted", e->predicted, "Predicted mesh")->required();
  eval->add_option("ground_truth", e->ground_truth, "Ground-truth mesh")
      ->required();
  eval->add_option("--json", e->json, "Also write the metrics as JSON");
  eval->add_option("--error-mesh", e->error_mesh,
                   "Also write the predicted mesh coloured by its distance to "
                   "the ground truth (PLY; green 0, yellow 5 mm, red 20 mm, "
                   "magenta 40 mm)");
  eval->add_option("--samples", e->eval.samples, "Samples per surface")
      ->capture_default_str();
  eval->add_option("--seed", e->eval.seed, "Sampling seed")
      ->capture_default_str();
  eval->callback([e] {
    e->eval.Check();
    const TriangleMesh predicted = ReadMesh(e->predicted);
    const TriangleMesh gt = ReadMesh(e->ground_truth);
    const MeshMetrics m = EvaluateMesh(predicted, gt, e->eval);
    std::cout << fmt::format(
        "{:>12} {:>9} {:>9} {:>8} {:>8} {:>8}\n{:>12.3f} {:>9.3f} {:>9.3f} "
        "{:>7.1f}% {:>7.1f}% {:>7.1f}%\n",
        "chamfer_mm", "p2s_mm", "s2p_mm", "<1mm", "<2mm", "<5mm", m.chamfer_mm,
        m.p2s_mm, m.s2p_mm, m.within_1mm, m.within_2mm, m.within_5mm);
    const MeshTopology t = AnalyzeTopology(predicted);
    std::cout << "topology: " << TopologyLine(t) << "\n";
    nlohmann::json j = m.ToJson();
    j["topology"] = {{"closed_manifold", t.IsClosedManifold()},
                     {"boundary_edges", t.boundary_edges},
                     {"nonmanifold_edges", t.nonmanifold_edges},
                     {"nonmanifold_vertices", t.nonmanifold_vertices},
                     {"degenerate_faces", t.degenerate_faces},
                     {"self_intersections", t.self_intersections}};
    if (!e->json.empty()) WriteFileAtomic(e->json, j.dump(2) + "\n");
    if (!e->error_mesh.empty())
      WriteMesh(e->error_mesh, ColorByError(predicted, gt));
  });

  auto g = std::make_shared<EvalRigCommandOptions>();
  CLI::App* eval_rig = app.add_subcommand(
      "eval-rig",
      "Pose error of each camera (degrees, mm) against the true rig, after "
      "the similarity that best aligns the camera centres");
  eval_rig
      ->add_option(
          "estimated", g->estimated,
          "cameras.json to evaluate (e.g. WORKDIR/cameras_refined.json)")
      ->required();
  eval_rig->add_option("truth", g->truth, "True cameras.json")->required();
  eval_rig->add_option("--json", g->json, "Also write the errors as JSON");
  eval_rig->callback([g] {
    const RigMetrics m =
        EvaluateRig(ReadCamerasJson(g->estimated), ReadCamerasJson(g->truth));
    std::cout << fmt::format("{:<12} {:>12} {:>10} {:>10} {:>12}\n", "camera",
                             "rotation_deg", "center_mm", "focal_%",
                             "principal_px");
    constexpr const char* kRow =
        "{:<12} {:>12.4f} {:>10.2f} {:>10.3f} {:>12.2f}\n";
    for (const CameraPoseError& c : m.cameras)
      std::cout << fmt::format(kRow, c.name, c.rotation_deg, c.center_mm,
                               c.focal_percent, c.principal_px);
    std::cout << fmt::format(kRow, "mean", m.mean_rotation_deg,
                             m.mean_center_mm, m.mean_focal_percent,
                             m.mean_principal_px);
    if (!g->json.empty()) WriteFileAtomic(g->json, m.ToJson().dump(2) + "\n");
  });

  auto r = std::make_shared<RepairMeshCommandOptions>();
  CLI::App* repair = app.add_subcommand(
      "repair-mesh",
      "Make a closed mesh 2-manifold without opening holes (what every mesh "
      "we write goes through), and print its topology before and after");
  repair->add_option("input", r->input, "Mesh to repair")->required();
  repair->add_option("-o,--output", r->output, "Repaired mesh")->required();
  repair->callback([r] {
    TriangleMesh mesh = ReadMesh(r->input);
    if (mesh.HasUvs())
      Fail(
          "{}: has texture coordinates; repair-mesh works on untextured "
          "meshes",
          r->input);
    std::cout << "before: " << TopologyLine(AnalyzeTopology(mesh)) << "\n";
    const ManifoldRepairStats s = RepairManifold(&mesh);
    std::cout << fmt::format(
        "repair: {} holes filled, {} edges collapsed, {} flipped, {} faces "
        "dropped, {} vertices split, {} edges split, {} vertex moves "
        "against crossings\nafter:  {}\n",
        s.filled_holes, s.collapsed_edges, s.flipped_edges, s.dropped_faces,
        s.split_vertices, s.split_edges, s.smoothed_vertices,
        TopologyLine(AnalyzeTopology(mesh)));
    WriteMesh(r->output, mesh);
  });
}

}  // namespace diffustereo
