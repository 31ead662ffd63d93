// import and info.
#include <fmt/format.h>

#include <iostream>
#include <memory>
#include <sstream>

#include "diffustereo/exe/commands.h"
#include "diffustereo/io/capture.h"
#include "diffustereo/io/capture_info.h"
#include "diffustereo/io/colmap.h"
#include "diffustereo/io/diffustereo_layout.h"
#include "diffustereo/io/image.h"
#include "diffustereo/pipeline/batch.h"
#include "diffustereo/segment/capture_masks.h"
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
  std::string rows = "auto";
  bool sequence = false;  // OUT/<frame>/ per frame + OUT/sequence.json
  double fps = 30;
  void Check() const {
    if (format != "colmap" && format != "diffustereo")
      Fail("import: --format must be 'colmap' or 'diffustereo', got '{}'",
           format);
    if (sequence && !subject.empty())
      Fail("import: --sequence imports every subject; drop --subject");
    if (!(fps > 0)) Fail("import: --fps must be positive");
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

struct MasksCommandOptions {
  std::string capture;
  std::string background, output, key, compare, json;
  CaptureMasksOptions masks;
  bool no_grabcut = false;

  // Parses --key R,G,B into the BGR key and fills `masks`.
  void Finish() {
    masks.background_dir = background;
    masks.output_dir = output;
    masks.mask.grabcut = !no_grabcut;
    if (!key.empty()) {
      double r = 0, g = 0, b = 0;
      char c1 = 0, c2 = 0;
      std::stringstream in(key);
      if (!(in >> r >> c1 >> g >> c2 >> b) || c1 != ',' || c2 != ',' ||
          !in.eof() || r < 0 || g < 0 || b < 0 || r > 255 || g > 255 || b > 255)
        Fail("--key: expected R,G,B in 0..255 (e.g. 40,180,60), got '{}'", key);
      masks.key_bgr = cv::Vec3d(b, g, r);
    }
    masks.Check();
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
  cmd->add_option("--rows", options->rows,
                  "DiffuStereo layout: K for image rows top-down (opencv), "
                  "bottom-up (rows-up: taichi / DeepMultiCap renders), or "
                  "auto: whichever the masks agree with")
      ->capture_default_str();
  cmd->add_flag("--sequence", options->sequence,
                "A sequence: one calibration, many frames (COLMAP: "
                "SRC/frames/<frame>/images/; DiffuStereo: every subject is "
                "a frame) into OUT/<frame>/ and OUT/sequence.json");
  cmd->add_option("--fps", options->fps, "--sequence: frame rate")
      ->capture_default_str();
  cmd->callback([options] {
    options->Check();
    if (options->sequence) {
      ImportOptions import;
      import.rows = ParseRowConvention(options->rows);
      if (options->format == "colmap")
        ImportColmapSequence(options->src, options->out, options->fps);
      else
        ImportDiffuStereoSequence(options->src, options->out, import,
                                  options->fps);
      const std::vector<fs::path> frames = FindCaptures(options->out);
      std::cout << fmt::format("{}: {} frames\n", options->out, frames.size());
      std::cout << FormatCaptureInfo(DescribeCapture(ReadCapture(frames[0])));
      return;
    }
    if (options->format == "colmap") {
      ImportColmap(options->src, options->out);
    } else {
      ImportOptions import;
      import.subject = options->subject;
      import.rows = ParseRowConvention(options->rows);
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

void RegisterMasksCommand(CLI::App& app) {
  auto o = std::make_shared<MasksCommandOptions>();
  CLI::App* cmd = app.add_subcommand(
      "masks",
      "Person masks from clean plates of the empty stage (--background) or "
      "a green screen (--chroma), written to CAPTURE/masks/");
  cmd->add_option("capture", o->capture, "Capture directory")->required();
  cmd->add_option("--background", o->background,
                  "Clean plates, one per camera (<name>.png|jpg)");
  cmd->add_flag("--chroma", o->masks.chroma, "Chroma key (green screen)");
  cmd->add_option("--key", o->key,
                  "Chroma key colour R,G,B (default: the image border's)");
  cmd->add_option("-o,--output", o->output,
                  "Mask directory (default CAPTURE/masks)");
  cmd->add_flag("--force", o->masks.force, "Replace existing masks");
  cmd->add_option("--threshold", o->masks.mask.color_sigmas,
                  "Colour difference that is the person, in noise sigmas")
      ->capture_default_str();
  cmd->add_option("--shadow-floor", o->masks.mask.min_shadow_brightness,
                  "Darkest a shadow gets, as a share of the plate's "
                  "brightness; darker is the person")
      ->capture_default_str();
  cmd->add_flag("--no-grabcut", o->no_grabcut,
                "Skip the grabCut decision of ambiguous pixels");
  cmd->add_option("--compare", o->compare,
                  "Reference masks (same names): print the IoU per view");
  cmd->add_option("--json", o->json, "Also write per-view statistics as JSON");
  cmd->callback([o] {
    o->Finish();
    const Capture capture = ReadCapture(o->capture);
    const std::vector<ViewMask> views =
        WriteCaptureMasks(capture, o->masks, o->compare);
    nlohmann::json out;
    out["views"] = nlohmann::json::array();
    double iou_sum = 0;
    for (const ViewMask& v : views) {
      nlohmann::json j;
      j["camera"] = v.camera;
      j["foreground_share"] = v.stats.foreground_share;
      j["shadow_share"] = v.stats.shadow_share;
      j["noise_sigma"] = v.stats.noise_sigma;
      if (v.iou) {
        j["iou"] = *v.iou;
        iou_sum += *v.iou;
      }
      out["views"].push_back(j);
    }
    const fs::path dir =
        o->output.empty() ? capture.dir / "masks" : fs::path(o->output);
    std::cout << fmt::format("wrote {} masks to {}\n", views.size(),
                             dir.string());
    if (!o->compare.empty()) {
      out["mean_iou"] = iou_sum / views.size();
      std::cout << fmt::format("mean IoU against {}: {:.4f}\n", o->compare,
                               iou_sum / views.size());
    }
    if (!o->json.empty()) WriteFileAtomic(o->json, out.dump(2) + "\n");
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
