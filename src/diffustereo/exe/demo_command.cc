// demo: the README's first command. Generates a sample capture from the
// bundled body model, reconstructs it with reconstruct's defaults and
// evaluates it against its ground truth.
#include <fmt/format.h>

#include <chrono>
#include <iostream>
#include <memory>

#include "diffustereo/exe/commands.h"
#include "diffustereo/io/capture.h"
#include "diffustereo/io/capture_info.h"
#include "diffustereo/io/image.h"
#include "diffustereo/io/mesh_io.h"
#include "diffustereo/pipeline/reconstruct.h"
#include "diffustereo/synth/synth_capture.h"
#include "diffustereo/util/data_dir.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/log.h"

namespace diffustereo {

namespace {

struct DemoOptions {
  std::string out = "out/demo";
  int resolution = 1024;
  int views = 8;
  uint64_t seed = 1;
  std::string method = "classical";
  int steps = 10;
  int eval_samples = MeshEvalOptions().samples;
  void Check() const {
    if (resolution < 64 || resolution > 8192)
      Fail("demo: --resolution must be within 64..8192, got {}", resolution);
    if (views < 2) Fail("demo: --views must be at least 2, got {}", views);
  }
};

void RunDemo(const DemoOptions& options) {
  options.Check();
  const auto start = std::chrono::steady_clock::now();
  const fs::path capture_dir = fs::path(options.out) / "capture";
  LogInfo(
      "demo: generating a person (seed {}) and rendering {} views at "
      "{}x{} into {}",
      options.seed, options.views, options.resolution, options.resolution,
      capture_dir.string());
  const BodyModel body = BodyModel::Load(DataDir() / "makehuman");
  SynthOptions synth;
  synth.seed = options.seed;
  synth.views = options.views;
  synth.resolution = options.resolution;
  synth.progress = [](int done, int total) {
    LogInfo("  rendered view {}/{}", done, total);
  };
  const SynthResult result = SynthesizeCapture(&body, synth, capture_dir);
  const fs::path preview = fs::path(options.out) / "preview.png";
  WriteImageAtomic(preview,
                   ContactSheet(capture_dir, 256,
                                fmt::format("seed {}: {}", options.seed,
                                            result.description)));

  const Capture capture = ReadCapture(capture_dir);
  std::cout << FormatCaptureInfo(DescribeCapture(capture));

  ReconstructOptions reconstruct;
  reconstruct.method = ParseStereoMethod(options.method);
  reconstruct.steps = options.steps;
  LogInfo("demo: reconstructing it ({} stereo)", options.method);
  reconstruct.eval.samples = options.eval_samples;
  reconstruct.force = true;
  const ReconstructResult r = Reconstruct(
      capture_dir, fs::path(options.out) / "reconstruction", reconstruct);
  PrintReconstructSummary(r);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count();
  std::cout << fmt::format(
      "\ndemo: {} ({} triangles), done in {:.1f} s\ncapture: {}\n"
      "preview: {}\nopen the report: {}\n",
      result.description, result.num_triangles, seconds, capture_dir.string(),
      preview.string(), r.report_path.string());
}

}  // namespace

void RegisterDemoCommand(CLI::App& app) {
  auto options = std::make_shared<DemoOptions>();
  CLI::App* cmd = app.add_subcommand(
      "demo", "Build a sample capture and run every available stage on it");
  cmd->add_option("-o,--output", options->out, "Output directory")
      ->capture_default_str();
  cmd->add_option("--resolution", options->resolution, "Image size (pixels)")
      ->capture_default_str();
  cmd->add_option("--views", options->views, "Number of cameras")
      ->capture_default_str();
  cmd->add_option("--seed", options->seed, "Seed of the generated person")
      ->capture_default_str();
  cmd->add_option("--eval-samples", options->eval_samples,
                  "Surface samples per mesh for the evaluation")
      ->capture_default_str();
  cmd->add_option("--method", options->method,
                  "Stereo: classical | diffusion | nodiff | coarse")
      ->capture_default_str();
  cmd->add_option("--steps", options->steps,
                  "Reverse diffusion steps (--method diffusion)")
      ->capture_default_str();
  cmd->callback([options] { RunDemo(*options); });
}

}  // namespace diffustereo
