// fit-body and eval-body.
#include <fmt/format.h>

#include <iostream>
#include <memory>

#include "diffustereo/body/body_io.h"
#include "diffustereo/coarse/body_prior.h"
#include "diffustereo/exe/commands.h"
#include "diffustereo/io/capture.h"
#include "diffustereo/io/image.h"
#include "diffustereo/io/mesh_io.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/log.h"

namespace diffustereo {

namespace fs = std::filesystem;

namespace {

struct FitBodyCommandOptions {
  std::string capture, workdir;
  BodyPriorOptions prior;
};

struct EvalBodyCommandOptions {
  std::string fitted, truth, json;
};

}  // namespace

void RegisterBodyCommands(CLI::App& app) {
  auto o = std::make_shared<FitBodyCommandOptions>();
  CLI::App* cmd = app.add_subcommand(
      "fit-body",
      "Fit the body model to a capture's coarse matches and masks (after "
      "`coarse`): WORKDIR/body.json, body.ply, body.bvh, clothed_body.ply");
  cmd->add_option("capture", o->capture, "Capture directory")->required();
  cmd->add_option("workdir", o->workdir, "The coarse stage's work directory")
      ->required();
  cmd->add_option("--body-model", o->prior.model_dir,
                  "MakeHuman body directory (default: the bundled one)");
  cmd->add_option("--yaw-starts", o->prior.fit.yaw_starts,
                  "Initial headings tried")
      ->capture_default_str();
  cmd->add_option("--points", o->prior.fit.max_points,
                  "Surface points fitted to")
      ->capture_default_str();
  cmd->add_option("--coverage-weight", o->prior.fit.coverage_weight,
                  "Weight of the mask contours pulling the body outwards")
      ->capture_default_str();
  cmd->add_option("--silhouette-weight", o->prior.fit.silhouette_weight,
                  "Weight of the body staying inside the masks")
      ->capture_default_str();
  cmd->add_option("--outside-weight", o->prior.fit.outside_weight,
                  "Weight of the points outside the body (cloth) pulling it")
      ->capture_default_str();
  cmd->callback([o] {
    o->prior.Check();
    Capture capture = ReadCapture(o->capture);
    // The matches follow the rig the coarse stage used.
    UseRefinedRig(RefinedCamerasPath(o->workdir), &capture);
    const Rig rig = capture.UndistortedRig();
    const MvsResult match = ReadCoarseMatches(rig, o->workdir);
    std::vector<cv::Mat> masks;
    for (size_t i = 0; i < rig.cameras.size(); ++i)
      masks.push_back(capture.LoadMask(static_cast<int>(i)));
    fs::path hull_path = fs::path(o->workdir) / "hull.ply";
    if (!fs::exists(hull_path)) hull_path = fs::path(o->workdir) / "coarse.ply";
    const TriangleMesh hull = ReadMesh(hull_path);
    const BodyPrior prior =
        FitBodyPrior(rig, masks, match, hull, o->prior,
                     [](const std::string& s) { LogInfo("  {}", s); });
    WriteBodyPrior(o->workdir, prior, o->prior);
    const BodyFit& f = prior.fit;
    std::cout << fmt::format(
        "{}: body fit {} in {:.1f} s: median point distance {:.1f} mm, {:.0f} "
        "% of the points near it, {:.2f} % of its pixels outside the "
        "masks, {:.2f} % of it inside itself{}\n",
        (fs::path(o->workdir) / "body.json").string(),
        f.used ? "used" : "NOT used", f.seconds, 1e3 * f.median_distance_m,
        100 * f.near_share, 100 * f.outside_share,
        100 * f.self_penetration_share, f.used ? "" : " (" + f.reason + ")");
  });

  auto e = std::make_shared<EvalBodyCommandOptions>();
  CLI::App* eval = app.add_subcommand(
      "eval-body",
      "Joint position errors (mm) of a body fit against the ground truth "
      "(e.g. CAPTURE/gt/body.json)");
  eval->add_option("fitted", e->fitted, "Fitted body.json")->required();
  eval->add_option("truth", e->truth, "Ground-truth body.json")->required();
  eval->add_option("--json", e->json, "Also write the errors as JSON");
  eval->callback([e] {
    const BodyJointErrors err =
        CompareJoints(ReadBodyJoints(e->fitted), ReadBodyJoints(e->truth));
    for (const std::string& name : ScoredJoints())
      std::cout << fmt::format("{:>14} {:7.1f} mm\n", name,
                               err.joint_mm.at(name));
    std::cout << fmt::format(
        "mean {:.1f} mm, wrists and ankles {:.1f} mm, max {:.1f} mm\n",
        err.mean_mm, err.extremity_mm, err.max_mm);
    if (!e->json.empty()) {
      nlohmann::json j = {{"mean_mm", err.mean_mm},
                          {"extremity_mm", err.extremity_mm},
                          {"max_mm", err.max_mm},
                          {"joints_mm", err.joint_mm}};
      WriteFileAtomic(e->json, j.dump(2) + "\n");
    }
  });
}

}  // namespace diffustereo
