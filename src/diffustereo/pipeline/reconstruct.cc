#include "diffustereo/pipeline/reconstruct.h"

#include <fmt/format.h>
#include <sys/resource.h>
#include <unistd.h>

#include <chrono>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>

#include "diffustereo/io/capture.h"
#include "diffustereo/io/image.h"
#include "diffustereo/io/mesh_io.h"
#include "diffustereo/pipeline/report.h"
#include "diffustereo/stereo/stereo_stage.h"
#include "diffustereo/texture/texture_stage.h"
#include "diffustereo/util/data_dir.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/interrupt.h"
#include "diffustereo/util/log.h"

namespace diffustereo {

namespace fs = std::filesystem;

void ReconstructOptions::Check() const {
  if (steps < 1 || steps > 1000)
    Fail("reconstruct: --steps must be within 1..1000, got {}", steps);
  if (!(min_confidence >= 0 && min_confidence <= 1))
    Fail("reconstruct: --min-confidence must be within [0, 1], got {}",
         min_confidence);
  CheckModelUse("reconstruct", method, model_path);
  fuse.Check();
  gate.Check();
  hull.Check();
  eval.Check();
  if (!coarse_mesh.empty()) RequireFile(coarse_mesh, "coarse mesh");
  if (masks.Enabled()) masks.Check();
  if (texture) texture_options.Check();
}

double PeakMemoryMiB() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return static_cast<double>(usage.ru_maxrss) / 1024.0;  // KiB on Linux
}

namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point a) {
  return std::chrono::duration<double>(Clock::now() - a).count();
}

// One status line for the whole run: stage, view, step and ETA. On a
// terminal it is rewritten in place; otherwise a line every few seconds.
class ProgressLine {
 public:
  using Callback = std::function<void(const std::string&, double)>;
  explicit ProgressLine(Callback callback)
      : tty_(isatty(STDERR_FILENO) != 0), callback_(std::move(callback)) {}
  ~ProgressLine() { Finish(); }
  void Stage(int index, int count, const std::string& name) {
    Finish();
    stage_ = fmt::format("[{}/{}] {}", index, count, name);
    stage_start_ = Clock::now();
    Show("", -1);
  }
  // `fraction` of the stage done (< 0: unknown).
  void Show(const std::string& detail, double fraction) {
    // Every stage reports progress often: a safe point to stop at.
    ThrowIfInterrupted();
    if (callback_) {
      callback_(detail.empty() ? stage_ : stage_ + "  " + detail, fraction);
      return;
    }
    const auto now = Clock::now();
    if (!tty_ && fraction >= 0 &&
        std::chrono::duration<double>(now - last_).count() < 5.0)
      return;
    last_ = now;
    std::string line = stage_;
    if (!detail.empty()) line += "  " + detail;
    const double elapsed = Seconds(stage_start_);
    if (fraction > 0.02) {
      const double eta = elapsed * (1 - fraction) / fraction;
      line += fmt::format("  {:.0f}%  ETA {:.0f} s", 100 * fraction, eta);
    }
    if (tty_) {
      std::cerr << "\r" << line << "\x1b[K" << std::flush;
      open_ = true;
    } else {
      std::cerr << line << "\n";
    }
  }
  void Finish() {
    if (open_) std::cerr << "\n";
    open_ = false;
  }

 private:
  bool tty_;
  Callback callback_;
  bool open_ = false;
  std::string stage_;
  Clock::time_point stage_start_ = Clock::now(), last_ = {};
};

void CopyAtomic(const fs::path& from, const fs::path& to) {
  WriteFileAtomic(to, ReadFile(from));
}

// The stereo stage found no pair for any view (stereo.json "pairs" empty).
bool NoViewRefined(const fs::path& stereo_dir) {
  if (!fs::exists(stereo_dir / "stereo.json")) return false;
  const auto info = nlohmann::json::parse(ReadFile(stereo_dir / "stereo.json"),
                                          nullptr, false);
  return !info.is_discarded() && info.contains("pairs") &&
         info["pairs"].is_array() && info["pairs"].empty();
}

// Masks from plates or a chroma key, written into the capture, when it has
// none; a capture with masks keeps them. Returns whether it made them.
bool MakeMissingMasks(const Capture& capture,
                      const CaptureMasksOptions& options) {
  if (!options.Enabled()) return false;
  if (!CaptureHasNoMasks(capture)) {
    LogInfo(
        "{} has masks: keeping them (not making new ones from {})",
        capture.dir.string(),
        options.chroma ? "the chroma key" : options.background_dir.string());
    return false;
  }
  LogInfo("{}: no masks; making them from {}", capture.dir.string(),
          options.chroma ? "the chroma key" : options.background_dir.string());
  WriteCaptureMasks(capture, options);
  return true;
}

}  // namespace

namespace {

// One reconstruct run: its inputs, the state shared by the stages (whether
// an earlier stage re-ran, the timings) and one method per step.
class ReconstructRun {
 public:
  ReconstructRun(const Capture& capture, const fs::path& out,
                 const ReconstructOptions& options)
      : options_(options),
        capture_(capture),
        rig_(capture_.UndistortedRig()),
        out_(out),
        work_(out / "work"),
        method_name_(StereoMethodName(options.method)),
        model_path_(ModelPath()),
        stereo_dir_(StereoDir(work_, options.method)),
        dirty_(options.force),
        progress_(options.progress) {}

  ReconstructResult Run() {
    CheckInputs();
    LoadEarlierTimings();
    total_start_ = Clock::now();
    if (made_masks_) result_.stages.push_back({"masks", masks_s_, false});
    Coarse();
    UseCoarseRig();
    Stereo();
    Fusion();
    if (options_.texture) Texture();
    progress_.Finish();
    Evaluate();
    WriteTimings();
    if (options_.report) Report();
    return result_;
  }

 private:
  bool Learned() const { return UsesModel(options_.method); }

  std::string ModelPath() const {
    if (!Learned()) return {};
    return options_.model_path.empty()
               ? (ModelsDir() / (method_name_ + ".dsm")).string()
               : options_.model_path;
  }

  // Fails now, not after minutes of work: the model, the output directory,
  // every image and mask (made first from plates when asked).
  void CheckInputs() {
    if (Learned()) {
      RequireFile(model_path_, "stereo model");
      StereoStageOptions check;
      check.method = options_.method;
      check.model_path = model_path_;
      LoadStereoModel(check);
    }
    if (options_.texture) CheckTextureViewNames();
    RequireWritableDirectory(out_);
    const auto masks_start = Clock::now();
    made_masks_ = MakeMissingMasks(capture_, options_.masks);
    masks_s_ = Seconds(masks_start);
    for (int i = 0; i < NumViews(); ++i) {
      ThrowIfInterrupted();
      capture_.LoadImage(i);
      capture_.LoadMask(i);
    }
    if (const int stale = RemoveStaleTempFiles(out_))
      LogInfo("removed {} temp file(s) of an earlier, killed run", stale);
  }

  // --texture-views / --texture-exclude-views name cameras of the rig: a typo
  // fails now, not after stereo and fusion.
  void CheckTextureViewNames() const {
    const TextureStageOptions& t = options_.texture_options;
    for (const auto* names : {&t.views, &t.exclude_views})
      for (const std::string& name : *names) {
        bool found = false;
        std::string all;
        for (const Camera& c : rig_.cameras) {
          found = found || c.name == name;
          all += (all.empty() ? "" : ", ") + c.name;
        }
        if (!found)
          Fail("capture {}: no camera named '{}' for the texture (cameras: {})",
               capture_.dir.string(), name, all);
      }
  }

  // A skipped stage reports the time it took when it ran.
  void LoadEarlierTimings() {
    if (!fs::exists(out_ / "timings.json")) return;
    const auto old =
        nlohmann::json::parse(ReadFile(out_ / "timings.json"), nullptr, false);
    if (old.is_object() && old.contains("stages") && old["stages"].is_array())
      for (const auto& st : old["stages"])
        if (st.is_object() && st.value("seconds", -1.0) >= 0)
          earlier_s_[st.value("name", "")] = st.value("seconds", 0.0);
  }

  void Finish(StageTiming& t, Clock::time_point start) {
    t.seconds = Seconds(start);
    if (t.skipped && earlier_s_.count(t.name)) t.seconds = earlier_s_[t.name];
    result_.stages.push_back(t);
  }

  int NumViews() const { return static_cast<int>(rig_.cameras.size()); }

  // Finished with the same coarse method (or the same given mesh).
  bool CoarseDone() const {
    if (dirty_ || !fs::exists(work_ / "coarse.json")) return false;
    const auto info =
        nlohmann::json::parse(ReadFile(work_ / "coarse.json"), nullptr, false);
    const std::string want = options_.coarse_mesh.empty()
                                 ? CoarseMethodName(options_.coarse_method)
                                 : "given";
    if (info.is_discarded() || info.value("method", "") != want) return false;
    // Made before the depths followed the refined rig, or its rig is lost.
    const std::string depth_rig = info.value("depth_rig", "");
    if (depth_rig.empty() ||
        (depth_rig == "refined") != fs::exists(RefinedCamerasPath(work_)))
      return false;
    const bool prior = info.contains("body_prior") &&
                       info["body_prior"].value("enabled", false);
    return want != "mvs" ||
           (prior == options_.body_prior &&
            info.value("refine_rig", true) == options_.refine_rig &&
            info.value("refine_intrinsics", false) ==
                options_.refine_intrinsics);
  }

  void Coarse() {
    progress_.Stage(1, NumStages(),
                    options_.coarse_method == CoarseMethod::kMvs &&
                            options_.coarse_mesh.empty()
                        ? "coarse (visual hull, matching, meshing)"
                        : "coarse (visual hull, coarse depth)");
    const auto start = Clock::now();
    StageTiming t{"coarse", 0, true};
    if (!CoarseDone()) {
      // Its marker goes first, so a stop midway reruns the stage.
      std::error_code ec;
      fs::remove(work_ / "coarse.json", ec);
      CoarseOptions coarse;
      coarse.hull = options_.hull;
      coarse.method = options_.coarse_method;
      coarse.coarse_mesh = options_.coarse_mesh;
      coarse.body.enabled = options_.body_prior;
      coarse.refine_rig = options_.refine_rig;
      coarse.refinement.refine_intrinsics = options_.refine_intrinsics;
      // The stereo stage makes its own pair data; the maps on disk are for
      // training and inspection (`coarse`), and at 4K they are 0.5 GB and
      // a minute of writing.
      coarse.write_pair_maps = false;
      coarse.progress = [&](const std::string& s) { progress_.Show(s, -1); };
      RunCoarse(capture_, work_, coarse);
      fs::remove(out_ / "hull.ply", ec);
      t.skipped = false;
      dirty_ = true;
    }
    CopyAtomic(work_ / "coarse.ply", out_ / "coarse.ply");
    const bool has_hull = options_.coarse_mesh.empty() &&
                          options_.coarse_method == CoarseMethod::kMvs &&
                          fs::exists(work_ / "hull.ply");
    if (has_hull) CopyAtomic(work_ / "hull.ply", out_ / "hull.ply");
    for (const char* name :
         {"body.json", "body.ply", "body.bvh", "cameras_refined.json"}) {
      std::error_code ec;
      if (fs::exists(work_ / name))
        CopyAtomic(work_ / name, out_ / name);
      else
        fs::remove(out_ / name, ec);
    }
    Finish(t, start);
  }

  // The stages after the coarse one use the rig it made its depths with:
  // the refined one when it kept it (cameras_refined.json).
  void UseCoarseRig() {
    if (UseRefinedRig(RefinedCamerasPath(work_), &capture_))
      LogInfo("using the refined rig {}", RefinedCamerasPath(work_).string());
    rig_ = capture_.UndistortedRig();
  }

  // Finished with the same steps and model.
  bool StereoDone() const {
    if (dirty_ || !fs::exists(stereo_dir_ / "stereo.json")) return false;
    const auto info = nlohmann::json::parse(
        ReadFile(stereo_dir_ / "stereo.json"), nullptr, false);
    return !info.is_discarded() && info.value("steps", -1) == options_.steps &&
           info.value("model", "") == model_path_ &&
           info.value("photo_gate", nlohmann::json()) ==
               PhotoGateSettings(options_.photo_gate, options_.method,
                                 options_.gate);
  }

  // The stage's progress (views, each with up to two pairs of `steps`) on
  // the run's progress line.
  void ReportStereoProgress(StereoStageOptions& stage) {
    struct Position {
      int view = -1, pair = 0;
      std::string last_view, label;
    };
    auto at = std::make_shared<Position>();
    const int n = NumViews();
    stage.progress = [this, at, n](const std::string& s) {
      const std::string name = s.substr(0, s.find(' '));
      if (name != at->last_view) {
        ++at->view;
        at->pair = 0;
        at->last_view = name;
      } else {
        ++at->pair;
      }
      at->label = fmt::format("view {}/{} {}", at->view + 1, n, s);
      progress_.Show(at->label, static_cast<double>(at->view) / n);
    };
    stage.inference.on_step = [this, at, n](int step, int steps) {
      const double f =
          (at->view + (at->pair + static_cast<double>(step) / steps) / 2.0) / n;
      progress_.Show(fmt::format("{}  step {}/{}", at->label, step, steps), f);
    };
  }

  void Stereo() {
    progress_.Stage(
        2, NumStages(),
        options_.method == StereoMethod::kDiffusion
            ? fmt::format("diffusion stereo ({} steps)", options_.steps)
            : fmt::format("{} stereo", method_name_));
    const auto start = Clock::now();
    StageTiming t{"stereo", 0, true};
    if (!StereoDone()) {
      StereoStageOptions stage;
      stage.method = options_.method;
      stage.model_path = model_path_;
      stage.inference.steps = options_.steps;
      stage.inference.min_confidence = options_.min_confidence;
      stage.inference.num_threads = options_.num_threads;
      stage.photo_gate = options_.photo_gate;
      stage.gate = options_.gate;
      // Inputs unchanged since the views on disk were made: keep them.
      stage.resume = !dirty_;
      ReportStereoProgress(stage);
      RunStereo(capture_, work_, stage);
      t.skipped = false;
      dirty_ = true;
    }
    for (const Camera& c : rig_.cameras)
      for (const char* kind : {"depth", "confidence"}) {
        const fs::path from = stereo_dir_ / kind / (c.name + ".tiff");
        if (fs::exists(from))
          CopyAtomic(from, out_ / kind / (c.name + ".tiff"));
      }
    Finish(t, start);
  }

  void Fusion() {
    result_.mesh_path = out_ / "mesh.ply";
    coarse_mesh_ = ReadMesh(out_ / "coarse.ply");
    progress_.Stage(3, NumStages(), "fusion (points, non-rigid ICP, Poisson)");
    const auto start = Clock::now();
    StageTiming t{"fusion", 0, true};
    if (dirty_ || !fs::exists(result_.mesh_path)) {
      std::error_code ec;
      fs::remove(result_.mesh_path, ec);
      const ViewInputs in = LoadViewInputs(capture_, out_);
      // With no partner every pixel is unrefined, and FuseViews returns the
      // coarse mesh itself, coloured.
      if (NoViewRefined(stereo_dir_))
        LogWarning(
            "no view has a stereo partner: the final mesh is the coarse mesh, "
            "coloured from the images");
      FuseReport report;
      mesh_ = FuseViews(
          rig_.cameras, in.depths, in.confidences, in.images, coarse_mesh_,
          options_.fuse, [&](const std::string& s) { progress_.Show(s, -1); },
          &report);
      WriteMesh(result_.mesh_path, mesh_);
      t.skipped = false;
    } else {
      mesh_ = ReadMesh(result_.mesh_path);
    }
    Finish(t, start);
  }

  int NumStages() const { return options_.texture ? 4 : 3; }

  // The fused mesh textured from the photos (texture_stage.h), into OUT.
  void Texture() {
    progress_.Stage(4, 4, "texture (views, charts, levelling, atlas)");
    const auto start = Clock::now();
    StageTiming t{"texture", 0, true};
    result_.textured_path = TexturedMeshFiles(out_).glb;
    const fs::path summary = out_ / "texture.json";
    const bool fused_now = result_.stages.back().name == "fusion" &&
                           !result_.stages.back().skipped;
    const auto done =
        fs::exists(summary)
            ? nlohmann::json::parse(ReadFile(summary), nullptr, false)
            : nlohmann::json();
    const bool same = done.is_object() && done.contains("options") &&
                      done["options"] == options_.texture_options.ToJson();
    if (dirty_ || fused_now || !same ||
        !fs::exists(TexturedMeshFiles(out_).glb)) {
      std::error_code ec;
      fs::remove(summary, ec);  // the marker goes first
      TextureStageOptions texture = options_.texture_options;
      texture.texture.num_threads = options_.num_threads;
      texture.texture.progress = [&](const std::string& s) {
        progress_.Show(s, -1);
      };
      RunTexture(capture_, mesh_, out_, texture);
      t.skipped = false;
    }
    Finish(t, start);
  }

  // Against the ground truth, when the capture has it.
  void Evaluate() {
    if (!fs::exists(capture_.GtMeshPath())) return;
    LogInfo("evaluating against {}", capture_.GtMeshPath().string());
    const TriangleMesh gt = ReadMesh(capture_.GtMeshPath());
    result_.coarse_metrics = EvaluateMesh(coarse_mesh_, gt, options_.eval);
    result_.mesh_metrics = EvaluateMesh(mesh_, gt, options_.eval);
    nlohmann::json metrics = {{"coarse", result_.coarse_metrics->ToJson()},
                              {"mesh", result_.mesh_metrics->ToJson()}};
    if (fs::exists(out_ / "hull.ply")) {
      result_.hull_metrics =
          EvaluateMesh(ReadMesh(out_ / "hull.ply"), gt, options_.eval);
      metrics["hull"] = result_.hull_metrics->ToJson();
    }
    WriteFileAtomic(out_ / "metrics.json", metrics.dump(2) + "\n");
  }

  void WriteTimings() {
    result_.peak_memory_mib = PeakMemoryMiB();
    timings_ = {{"stages", nlohmann::json::array()},
                {"total_s", Seconds(total_start_)},
                {"peak_memory_mib", result_.peak_memory_mib},
                {"steps", options_.steps},
                {"method", method_name_},
                {"model", model_path_}};
    for (const StageTiming& t : result_.stages)
      timings_["stages"].push_back(
          {{"name", t.name}, {"seconds", t.seconds}, {"skipped", t.skipped}});
    // The coarse stage's parts (hull, matching, meshing, maps), as it ran.
    if (fs::exists(work_ / "coarse.json")) {
      const auto info = nlohmann::json::parse(ReadFile(work_ / "coarse.json"),
                                              nullptr, false);
      if (!info.is_discarded() && info.contains("seconds"))
        timings_["coarse_parts"] = info["seconds"];
    }
    WriteFileAtomic(out_ / "timings.json", timings_.dump(2) + "\n");
  }

  void Report() {
    LogInfo("writing the report");
    ReportInputs in;
    in.capture = &capture_;
    in.out = out_;
    in.work = work_;
    in.mesh = &mesh_;
    in.coarse = &coarse_mesh_;
    in.coarse_metrics = result_.coarse_metrics;
    in.hull_metrics = result_.hull_metrics;
    in.mesh_metrics = result_.mesh_metrics;
    in.timings = timings_;
    // The textured mesh, for the 3D view (what RunTexture wrote).
    TriangleMesh textured;
    if (options_.texture) {
      textured = ReadMesh(TexturedMeshFiles(out_).obj);
      in.textured = &textured;
    }
    if (fs::exists(stereo_dir_ / "stereo.json"))
      in.stereo = nlohmann::json::parse(ReadFile(stereo_dir_ / "stereo.json"),
                                        nullptr, false);
    result_.report_path = WriteReport(in);
  }

  const ReconstructOptions& options_;
  Capture capture_;
  Rig rig_;  // capture_'s undistorted rig, refined after Coarse()
  const fs::path out_, work_;
  const std::string method_name_, model_path_;
  const fs::path stereo_dir_;
  bool dirty_;  // a stage re-ran: the later ones must too
  bool made_masks_ = false;
  double masks_s_ = 0;
  std::map<std::string, double> earlier_s_;
  Clock::time_point total_start_ = Clock::now();
  ProgressLine progress_;
  ReconstructResult result_;
  TriangleMesh coarse_mesh_, mesh_;
  nlohmann::json timings_;
};

}  // namespace

ReconstructResult Reconstruct(const fs::path& capture_dir, const fs::path& out,
                              const ReconstructOptions& options) {
  options.Check();
  return Reconstruct(ReadCapture(capture_dir), out, options);
}

ReconstructResult Reconstruct(const Capture& capture, const fs::path& out,
                              const ReconstructOptions& options) {
  options.Check();
  if (capture.dir.empty() && options.masks.Enabled())
    Fail("reconstruct: a capture in memory has no files to make masks from");
  return ReconstructRun(capture, out, options).Run();
}

}  // namespace diffustereo
