// stereo: refine every view's coarse depth against its ring neighbours.
#include <fmt/format.h>

#include <chrono>
#include <iostream>
#include <memory>
#include <sstream>

#include "diffustereo/coarse/coarse_stage.h"
#include "diffustereo/exe/commands.h"
#include "diffustereo/stereo/stereo_eval.h"
#include "diffustereo/stereo/stereo_stage.h"
#include "diffustereo/util/data_dir.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/log.h"

namespace diffustereo {

namespace {
struct StereoCommandOptions {
  std::string capture, workdir, method = "classical", model, views;
  StereoStageOptions stage;
};
}  // namespace

void AddPhotoGateOptions(CLI::App* cmd, bool* enabled, PhotoGateOptions* gate) {
  cmd->add_flag(
      "!--no-photo-gate", *enabled,
      "Take every refined pixel as it is (default: a pixel keeps its coarse "
      "depth unless the images agree better at the refined match)");
  cmd->add_option("--gate-margin", gate->margin,
                  "Photo gate: ZNCC gain the refined match needs")
      ->capture_default_str();
  cmd->add_option("--gate-min-zncc", gate->min_zncc,
                  "Photo gate: ZNCC the refined match must reach")
      ->capture_default_str();
  cmd->add_option("--gate-min-texture", gate->min_texture,
                  "Photo gate: grey standard deviation (0..1) below which a "
                  "window decides nothing and the coarse depth stays")
      ->capture_default_str();
}

void AddCostNetOptions(CLI::App* cmd, bool* keeps_classical,
                       double* min_confidence) {
  cmd->add_flag("!--costnet-alone", *keeps_classical,
                "costnet: the net's labels everywhere (default: the classical "
                "matcher's strong matches where it has them)");
  cmd->add_option("--min-confidence", *min_confidence,
                  "costnet: pixels whose label holds less probability keep "
                  "the coarse depth")
      ->capture_default_str();
}

void RegisterStereoCommand(CLI::App& app) {
  auto o = std::make_shared<StereoCommandOptions>();
  CLI::App* cmd = app.add_subcommand(
      "stereo",
      "Refine each view's coarse depth against both ring neighbours "
      "(reads the coarse stage's WORKDIR)");
  cmd->add_option("capture", o->capture, "Capture directory")->required();
  cmd->add_option("workdir", o->workdir, "Work directory of `coarse`")
      ->required();
  cmd->add_option("--method", o->method,
                  "diffusion | nodiff | costnet | classical | coarse")
      ->capture_default_str();
  AddCostNetOptions(cmd, &o->stage.costnet_keeps_classical,
                    &o->stage.inference.min_confidence);
  cmd->add_option("--model", o->model,
                  "Model file (default: models/<method>.dsm of the install)");
  cmd->add_flag("--deterministic", o->stage.inference.deterministic,
                "DDIM (eta = 0) reverse steps instead of DDPM's noisy ones");
  cmd->add_option("--steps", o->stage.inference.steps, "Reverse-process steps")
      ->capture_default_str();
  cmd->add_option("--tile", o->stage.inference.tile, "Tile side (pixels)")
      ->capture_default_str();
  cmd->add_option("--seed", o->stage.inference.seed, "Noise seed")
      ->capture_default_str();
  cmd->add_option("--views", o->views, "Only these views, e.g. cam00,cam03");
  AddPhotoGateOptions(cmd, &o->stage.photo_gate, &o->stage.gate);
  cmd->callback([o] {
    o->stage.method = ParseStereoMethod(o->method);
    CheckModelUse("stereo", o->stage.method, o->model);
    if (UsesModel(o->stage.method)) {
      o->stage.model_path = o->model.empty()
                                ? (ModelsDir() / (o->method + ".dsm")).string()
                                : o->model;
      if (!std::filesystem::exists(o->stage.model_path))
        Fail(
            "{}: model not found (train one with `diffustereo train`, or pass "
            "--model)",
            o->stage.model_path);
    }
    std::stringstream views(o->views);
    for (std::string v; std::getline(views, v, ',');)
      o->stage.views.push_back(v);
    o->stage.progress = [](const std::string& s) { LogInfo("  {}", s); };
    const auto start = std::chrono::steady_clock::now();
    RunStereo(ReadCapture(o->capture), o->workdir, o->stage);
    std::cout << fmt::format(
        "{}: {} done in {:.1f} s\n",
        StereoDir(o->workdir, o->stage.method).string(), o->method,
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
            .count());
  });
}

void RegisterEvalStereoCommand(CLI::App& app) {
  struct Options {
    std::vector<std::string> data;
    std::string model, nodiff_model, costnet_model, json,
        methods = "coarse,classical,nodiff,diffusion", coarse_method = "mvs";
    StereoEvalOptions eval;
  };
  auto o = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand(
      "eval-stereo",
      "The stereo table: flow error of cam00 against the extra<angle> "
      "cameras, per method and angle (captures from synth "
      "--extra-angles 20,30,45)");
  cmd->add_option("--data", o->data, "Captures or directories of captures")
      ->required();
  cmd->add_option("--model", o->model,
                  "Diffusion model (default models/diffusion.dsm)");
  cmd->add_option("--nodiff-model", o->nodiff_model,
                  "nodiff model (default models/nodiff.dsm)");
  cmd->add_option("--costnet-model", o->costnet_model,
                  "costnet model (default models/costnet.dsm)");
  AddCostNetOptions(cmd, &o->eval.costnet_keeps_classical,
                    &o->eval.inference.min_confidence);
  cmd->add_option("--methods", o->methods, "Rows to compute")
      ->capture_default_str();
  cmd->add_flag("--deterministic", o->eval.inference.deterministic,
                "DDIM (eta = 0) reverse steps instead of DDPM's noisy ones");
  cmd->add_option("--steps", o->eval.inference.steps, "Reverse-process steps")
      ->capture_default_str();
  cmd->add_option("--json", o->json, "Also write the table as JSON");
  cmd->add_option("--coarse-method", o->coarse_method,
                  "Coarse stage on the ring cameras: mvs | hull")
      ->capture_default_str();
  cmd->callback([o] {
    o->eval.coarse_matching =
        ParseCoarseMethod(o->coarse_method) == CoarseMethod::kMvs;
    for (const auto& d : o->data) o->eval.data.push_back(d);
    o->eval.methods.clear();
    std::stringstream in(o->methods);
    for (std::string m; std::getline(in, m, ',');) {
      ParseStereoMethod(m);
      o->eval.methods.push_back(m);
    }
    o->eval.models["diffusion"] =
        o->model.empty() ? (ModelsDir() / "diffusion.dsm").string() : o->model;
    o->eval.models["nodiff"] = o->nodiff_model.empty()
                                   ? (ModelsDir() / "nodiff.dsm").string()
                                   : o->nodiff_model;
    o->eval.models["costnet"] = o->costnet_model.empty()
                                    ? (ModelsDir() / "costnet.dsm").string()
                                    : o->costnet_model;
    o->eval.progress = [](const std::string& s) { LogInfo("  {}", s); };
    const nlohmann::json result = EvaluateStereo(o->eval);
    std::cout << FormatStereoTable(result);
    for (const auto& [method, s] : result["seconds_per_pair"].items())
      std::cout << fmt::format("{}: {:.2f} s per pair\n", method,
                               s.get<double>());
    if (!o->json.empty()) WriteFileAtomic(o->json, result.dump(2) + "\n");
  });
}

}  // namespace diffustereo
