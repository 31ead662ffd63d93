// synth and synth-set: generated clothed people rendered with exact ground
// truth.
#include <fmt/format.h>

#include <chrono>
#include <iostream>
#include <memory>
#include <sstream>

#include "diffustereo/exe/commands.h"
#include "diffustereo/io/image.h"
#include "diffustereo/synth/synth_capture.h"
#include "diffustereo/util/data_dir.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/log.h"

namespace diffustereo {

namespace {

struct SynthCommandOptions {
  SynthOptions synth;
  std::string out;
  std::string extra_angles;  // "20,30,45"
  std::string calib_noise;   // "MM,DEG"
  std::string backdrop = "plain";
  std::string preview;
  int count = 1;   // synth-set
  int frames = 8;  // synth-sequence
  double fps = 30;
  int keyframe_every = 15;
  bool force = false;  // synth-set: redo finished captures

  // Parses the comma lists into `synth` and checks everything.
  void Finish() {
    synth.extra_angles_deg.clear();
    if (!extra_angles.empty()) {
      std::stringstream in(extra_angles);
      std::string item;
      while (std::getline(in, item, ',')) {
        try {
          synth.extra_angles_deg.push_back(std::stod(item));
        } catch (const std::exception&) {
          Fail("--extra-angles: '{}' is not a number", item);
        }
      }
    }
    if (!calib_noise.empty()) {
      double mm = 0, deg = 0;
      char comma = 0;
      std::stringstream in(calib_noise);
      if (!(in >> mm >> comma >> deg) || comma != ',' || !in.eof())
        Fail("--calib-noise: expected MM,DEG (e.g. 2,0.1), got '{}'",
             calib_noise);
      synth.calib_noise_mm = mm;
      synth.calib_noise_deg = deg;
    }
    if (backdrop == "plain") {
      synth.backdrop = Backdrop::kPlain;
    } else if (backdrop == "random") {
      synth.backdrop = Backdrop::kRandom;
    } else if (backdrop == "green") {
      synth.backdrop = Backdrop::kGreen;
    } else {
      Fail("--backdrop must be 'plain', 'random' or 'green', got '{}'",
           backdrop);
    }
    if (count < 1) Fail("synth-set: --count must be at least 1, got {}", count);
    synth.Check();
  }
};

void AddSynthOptions(CLI::App* cmd, SynthCommandOptions& o) {
  cmd->add_option("-o,--output", o.out, "Output directory")->required();
  cmd->add_option("--seed", o.synth.seed, "Random seed")->capture_default_str();
  cmd->add_option("--views", o.synth.views, "Cameras on the ring")
      ->capture_default_str();
  cmd->add_option("--resolution", o.synth.resolution,
                  "Image width and height (pixels)")
      ->capture_default_str();
  cmd->add_option("--mesh", o.synth.mesh_path,
                  "Render this mesh (OBJ/PLY/GLB/FBX) instead of a generated "
                  "person");
  cmd->add_flag("--mannequin", o.synth.mannequin,
                "Render a mannequin (rounded cones on its own skeleton, not "
                "the body model) in a patterned suit instead of a person");
  cmd->add_flag("--skirt", o.synth.mannequin_options.skirt,
                "--mannequin: in a flared skirt");
  cmd->add_flag("--center", o.synth.center_mesh,
                "--mesh: put the feet on y = 0 and centre it");
  cmd->add_option("--scale-to-height", o.synth.scale_to_height_m,
                  "--mesh: scale to this height in metres");
  cmd->add_option("--extra-angles", o.extra_angles,
                  "Extra cameras at these angles from camera 0, e.g. 20,30,45");
  cmd->add_option("--calib-noise", o.calib_noise,
                  "Write cameras.json off by MM,DEG (images stay exact)");
  cmd->add_option("--focal-noise", o.synth.focal_noise_percent,
                  "Write cameras.json with each focal length off by this "
                  "share, in percent (sign random per camera)");
  cmd->add_option("--jitter-mm", o.synth.jitter_mm,
                  "Random displacement of each true camera (mm)");
  cmd->add_option("--jitter-deg", o.synth.jitter_deg,
                  "Random aim error of each true camera (degrees)");
  cmd->add_option("--supersample", o.synth.supersample,
                  "Samples per pixel along each axis")
      ->capture_default_str();
  cmd->add_option("--noise", o.synth.noise_sigma,
                  "Sensor noise sigma (8-bit levels)")
      ->capture_default_str();
  cmd->add_option("--blur", o.synth.blur_sigma_px, "Blur sigma (pixels)")
      ->capture_default_str();
  cmd->add_option("--specular", o.synth.specular, "Specular weight")
      ->capture_default_str();
  cmd->add_option("--backdrop", o.backdrop,
                  "plain | random | green (random and green: floor shadows, "
                  "and the clean plates in gt/background/)")
      ->capture_default_str();
  cmd->add_option("--subdivisions", o.synth.person.subdivisions,
                  "Loop subdivision levels of the body")
      ->capture_default_str();
  cmd->add_option("--preview", o.preview,
                  "Write a contact sheet of the views (PNG)");
}

std::unique_ptr<BodyModel> LoadBody(const SynthOptions& synth) {
  if (!synth.mesh_path.empty() || synth.mannequin) return nullptr;
  return std::make_unique<BodyModel>(BodyModel::Load(DataDir() / "makehuman"));
}

void RunSynth(SynthCommandOptions& o) {
  o.Finish();
  const auto start = std::chrono::steady_clock::now();
  const auto body = LoadBody(o.synth);
  o.synth.progress = [](int done, int total) {
    LogInfo("  rendered view {}/{}", done, total);
  };
  const SynthResult result = SynthesizeCapture(body.get(), o.synth, o.out);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count();
  std::cout << fmt::format("{}: {} ({} triangles), {} views, {:.1f} s\n", o.out,
                           result.description, result.num_triangles,
                           result.rig.cameras.size(), seconds);
  if (!o.preview.empty()) {
    WriteImageAtomic(o.preview,
                     ContactSheet(o.out, 256,
                                  fmt::format("seed {}: {}", o.synth.seed,
                                              result.description)));
    std::cout << "preview: " << o.preview << "\n";
  }
}

void RunSynthSet(SynthCommandOptions& o) {
  o.Finish();
  const auto body = LoadBody(o.synth);
  const auto start = std::chrono::steady_clock::now();
  int done = 0, skipped = 0;
  for (int k = 0; k < o.count; ++k) {
    SynthOptions synth = o.synth;
    synth.seed = o.synth.seed + k;
    const fs::path dir =
        fs::path(o.out) / fmt::format("person_{:05d}", synth.seed);
    std::error_code ec;
    if (!o.force && fs::exists(dir / "cameras.json", ec)) {
      ++skipped;
      continue;  // finished earlier: resume
    }
    const SynthResult result = SynthesizeCapture(body.get(), synth, dir);
    ++done;
    const double elapsed =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
            .count();
    const double eta = elapsed / done * (o.count - k - 1);
    const int width = 30, filled = width * (k + 1) / o.count;
    std::cerr << fmt::format("[{}{}] {}/{} {} ({}) ETA {:.0f} s\n",
                             std::string(filled, '#'),
                             std::string(width - filled, '.'), k + 1, o.count,
                             dir.filename().string(), result.description, eta);
  }
  std::cout << fmt::format("{}: {} captures written, {} already there\n", o.out,
                           done, skipped);
}

}  // namespace

void RunSynthSequence(SynthCommandOptions& o) {
  o.Finish();
  SequenceOptions seq;
  seq.synth = o.synth;
  seq.frames = o.frames;
  seq.fps = o.fps;
  seq.keyframe_every = o.keyframe_every;
  seq.force = o.force;
  seq.Check();
  const auto body = LoadBody(o.synth);
  if (!body) Fail("synth-sequence: generated people only (no --mesh)");
  const auto start = std::chrono::steady_clock::now();
  SynthesizeSequence(*body, seq, o.out, [&](int done, int total) {
    const double elapsed =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
            .count();
    LogInfo("frame {}/{}  ETA {:.0f} s", done, total,
            elapsed / done * (total - done));
  });
  std::cout << fmt::format("{}: {} frames at {} fps\n", o.out, o.frames, o.fps);
}

void RegisterSynthCommands(CLI::App& app) {
  auto single = std::make_shared<SynthCommandOptions>();
  CLI::App* cmd = app.add_subcommand(
      "synth",
      "Generate a clothed person and render a capture with exact "
      "ground truth");
  AddSynthOptions(cmd, *single);
  cmd->callback([single] { RunSynth(*single); });

  auto set = std::make_shared<SynthCommandOptions>();
  CLI::App* set_cmd =
      app.add_subcommand("synth-set",
                         "Generate COUNT captures with seeds SEED, SEED+1, ... "
                         "into DIR/person_<seed> (resumes)");
  AddSynthOptions(set_cmd, *set);
  set_cmd->add_option("--count", set->count, "Number of captures")->required();
  set_cmd->add_flag("--force", set->force, "Regenerate finished captures");
  set_cmd->callback([set] { RunSynthSet(*set); });

  auto seq = std::make_shared<SynthCommandOptions>();
  CLI::App* seq_cmd = app.add_subcommand(
      "synth-sequence",
      "One generated person moving smoothly, FRAMES captures from one rig "
      "into DIR/<frame>/ (resumes)");
  AddSynthOptions(seq_cmd, *seq);
  seq_cmd->add_option("--frames", seq->frames, "Number of frames")->required();
  seq_cmd->add_option("--fps", seq->fps, "Frame rate (sequence.json)")
      ->capture_default_str();
  seq_cmd
      ->add_option("--keyframe-every", seq->keyframe_every,
                   "Frames between keyframe poses")
      ->capture_default_str();
  seq_cmd->add_flag("--force", seq->force, "Regenerate finished frames");
  seq_cmd->callback([seq] { RunSynthSequence(*seq); });
}

}  // namespace diffustereo
