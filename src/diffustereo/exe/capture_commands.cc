// import and info.
#include <fmt/format.h>

#include <iostream>
#include <memory>

#include "diffustereo/exe/commands.h"
#include "diffustereo/io/capture.h"
#include "diffustereo/io/capture_info.h"
#include "diffustereo/io/colmap.h"
#include "diffustereo/io/diffustereo_layout.h"
#include "diffustereo/io/image.h"
#include "diffustereo/stereo/stereo_stage.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/log.h"

namespace diffustereo {

namespace {

struct ImportCommandOptions {
  std::string format;  // colmap | diffustereo
  std::string src;
  std::string out;
  std::string subject;
  void Check() const {
    if (format != "colmap" && format != "diffustereo")
      Fail("import: --format must be 'colmap' or 'diffustereo', got '{}'",
           format);
    std::error_code ec;
    if (!fs::is_directory(src, ec)) Fail("{}: source directory not found", src);
  }
};

struct ExportCommandOptions {
  std::string format = "colmap";
  std::string capture;
  std::string out;
  void Check() const {
    if (format != "colmap")
      Fail("export: --format must be 'colmap', got '{}'", format);
  }
};

struct InfoCommandOptions {
  std::string model;
  std::string capture;
  std::string json;  // optional output file
};

}  // namespace

void RegisterImportCommand(CLI::App& app) {
  auto options = std::make_shared<ImportCommandOptions>();
  CLI::App* cmd = app.add_subcommand(
      "import",
      "Convert a COLMAP text model or a DiffuStereo/DeepMultiCap "
      "dataset into a capture directory");
  cmd->add_option("--format", options->format, "colmap | diffustereo")
      ->required();
  cmd->add_option("src", options->src, "Source directory")->required();
  cmd->add_option("-o,--output", options->out, "Capture directory to write")
      ->required();
  cmd->add_option("--subject", options->subject,
                  "DiffuStereo layout: subject folder (default: the only one)");
  cmd->callback([options] {
    options->Check();
    if (options->format == "colmap") {
      ImportColmap(options->src, options->out);
    } else {
      ImportOptions import;
      import.subject = options->subject;
      ImportDiffuStereo(options->src, options->out, import);
    }
    const Capture capture = ReadCapture(options->out);
    std::cout << FormatCaptureInfo(DescribeCapture(capture));
  });
}

void RegisterExportCommand(CLI::App& app) {
  auto options = std::make_shared<ExportCommandOptions>();
  CLI::App* cmd = app.add_subcommand(
      "export", "Write a capture's rig as a COLMAP text model (+ images/)");
  cmd->add_option("--format", options->format, "colmap")->capture_default_str();
  cmd->add_option("capture", options->capture, "Capture directory")->required();
  cmd->add_option("-o,--output", options->out, "Output directory")->required();
  cmd->callback([options] {
    options->Check();
    const Capture capture = ReadCapture(options->capture);
    WriteColmapText(capture.rig, options->out);
    // COLMAP looks for images next to the model; names end in .png there.
    int copied = 0;
    for (const Camera& camera : capture.rig.cameras) {
      const fs::path image = capture.FindImage(camera.name);
      if (image.empty()) continue;
      WriteImageAtomic(
          fs::path(options->out) / "images" / (camera.name + ".png"),
          ReadColorImage(image));
      ++copied;
    }
    LogInfo("exported {} cameras and {} images to {}",
            capture.rig.cameras.size(), copied, options->out);
  });
}

void RegisterInfoCommand(CLI::App& app) {
  auto options = std::make_shared<InfoCommandOptions>();
  CLI::App* cmd = app.add_subcommand(
      "info", "Cameras, ring order, neighbour pairs and files of a capture");
  cmd->add_option("capture", options->capture, "Capture directory")->required();
  cmd->add_option("--json", options->json, "Also write the report as JSON");
  cmd->add_option("--model", options->model,
                  "Mark the stereo pairs for this model's trained angle range "
                  "(default 20-50 degrees)");
  cmd->callback([options] {
    const Capture capture = ReadCapture(options->capture);
    std::optional<StereoModel> model;
    if (!options->model.empty())
      model.emplace(StereoModel::Load(options->model));
    const auto [min_deg, max_deg] = PairAngleRange(model);
    const nlohmann::json info = DescribeCapture(capture, min_deg, max_deg);
    std::cout << FormatCaptureInfo(info);
    if (!options->json.empty())
      WriteFileAtomic(options->json, info.dump(2) + "\n");
  });
}

}  // namespace diffustereo
