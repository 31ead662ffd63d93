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
  fuse.Check();
  hull.Check();
  eval.Check();
  if (!coarse_mesh.empty()) RequireFile(coarse_mesh, "coarse mesh");
  if (masks.Enabled()) masks.Check();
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
  ProgressLine() : tty_(isatty(STDERR_FILENO) != 0) {}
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

ReconstructResult Reconstruct(const fs::path& capture_dir, const fs::path& out,
                              const ReconstructOptions& options) {
  options.Check();
  const Capture capture = ReadCapture(capture_dir);
  const Rig rig = capture.UndistortedRig();
  const int n = static_cast<int>(rig.cameras.size());
  const fs::path work = out / "work";
  const bool learned = options.method == StereoMethod::kDiffusion ||
                       options.method == StereoMethod::kNoDiff;
  const std::string method_name = StereoMethodName(options.method);
  const std::string model_path =
      !learned ? std::string()
      : options.model_path.empty()
          ? (ModelsDir() / (method_name + ".dsm")).string()
          : options.model_path;
  // Fail now, not after minutes of work: the model, the output directory.
  if (learned) {
    RequireFile(model_path, "stereo model");
    StereoStageOptions check;
    check.method = options.method;
    check.model_path = model_path;
    LoadStereoModel(check);
  }
  RequireWritableDirectory(out);
  const auto masks_start = Clock::now();
  const bool made_masks = MakeMissingMasks(capture, options.masks);
  const double masks_s = Seconds(masks_start);
  // Every image and mask decodes and has its camera's size.
  for (int i = 0; i < n; ++i) {
    ThrowIfInterrupted();
    capture.LoadImage(i);
    capture.LoadMask(i);
  }
  if (const int stale = RemoveStaleTempFiles(out))
    LogInfo("removed {} temp file(s) of an earlier, killed run", stale);
  ReconstructResult result;
  ProgressLine progress;
  bool dirty = options.force;
  // A skipped stage reports the time it took when it ran.
  std::map<std::string, double> earlier_s;
  if (fs::exists(out / "timings.json")) {
    const auto old =
        nlohmann::json::parse(ReadFile(out / "timings.json"), nullptr, false);
    if (old.is_object() && old.contains("stages") && old["stages"].is_array())
      for (const auto& st : old["stages"])
        if (st.is_object() && st.value("seconds", -1.0) >= 0)
          earlier_s[st.value("name", "")] = st.value("seconds", 0.0);
  }
  auto finish = [&](StageTiming& t, Clock::time_point start) {
    t.seconds = Seconds(start);
    if (t.skipped && earlier_s.count(t.name)) t.seconds = earlier_s[t.name];
    result.stages.push_back(t);
  };
  const auto total_start = Clock::now();
  if (made_masks) result.stages.push_back({"masks", masks_s, false});

  // 1. Coarse.
  {
    progress.Stage(1, 3,
                   options.coarse_method == CoarseMethod::kMvs &&
                           options.coarse_mesh.empty()
                       ? "coarse (visual hull, matching, meshing, pair maps)"
                       : "coarse (visual hull, coarse depth, pair maps)");
    const auto start = Clock::now();
    StageTiming t{"coarse", 0, true};
    bool done = !dirty && fs::exists(work / "coarse.json");
    if (done) {
      // Finished, but with another coarse method: run again.
      const auto info =
          nlohmann::json::parse(ReadFile(work / "coarse.json"), nullptr, false);
      const std::string want = options.coarse_mesh.empty()
                                   ? CoarseMethodName(options.coarse_method)
                                   : "given";
      done = !info.is_discarded() && info.value("method", "") == want;
    }
    if (!done) {
      // Its marker goes first, so a stop midway reruns the stage.
      std::error_code ec;
      fs::remove(work / "coarse.json", ec);
      CoarseOptions coarse;
      coarse.hull = options.hull;
      coarse.method = options.coarse_method;
      coarse.coarse_mesh = options.coarse_mesh;
      coarse.progress = [&](const std::string& s) { progress.Show(s, -1); };
      RunCoarse(capture, work, coarse);
      std::error_code none;
      fs::remove(out / "hull.ply", none);
      t.skipped = false;
      dirty = true;
    }
    CopyAtomic(work / "coarse.ply", out / "coarse.ply");
    const bool has_hull = options.coarse_mesh.empty() &&
                          options.coarse_method == CoarseMethod::kMvs &&
                          fs::exists(work / "hull.ply");
    if (has_hull) CopyAtomic(work / "hull.ply", out / "hull.ply");
    finish(t, start);
  }

  // 2. Stereo: both ring neighbours of every view.
  const fs::path stereo_dir = StereoDir(work, options.method);
  {
    progress.Stage(
        2, 3,
        options.method == StereoMethod::kDiffusion
            ? fmt::format("diffusion stereo ({} steps)", options.steps)
            : fmt::format("{} stereo", method_name));
    const auto start = Clock::now();
    StageTiming t{"stereo", 0, true};
    bool done = !dirty && fs::exists(stereo_dir / "stereo.json");
    if (done) {
      // Finished, but with other settings: run again.
      const auto info = nlohmann::json::parse(
          ReadFile(stereo_dir / "stereo.json"), nullptr, false);
      done = !info.is_discarded() && info.value("steps", -1) == options.steps &&
             info.value("model", "") == model_path;
    }
    if (!done) {
      StereoStageOptions stage;
      stage.method = options.method;
      stage.model_path = model_path;
      stage.inference.steps = options.steps;
      stage.inference.num_threads = options.num_threads;
      // Inputs unchanged since the views on disk were made: keep them.
      stage.resume = !dirty;
      // Fraction done: views, each with (up to) two pairs of `steps`.
      int view = -1;
      int pair = 0;
      std::string last_view, label;
      stage.progress = [&](const std::string& s) {
        const std::string name = s.substr(0, s.find(' '));
        if (name != last_view) {
          ++view;
          pair = 0;
          last_view = name;
        } else {
          ++pair;
        }
        label = fmt::format("view {}/{} {}", view + 1, n, s);
        progress.Show(label, static_cast<double>(view) / n);
      };
      stage.inference.on_step = [&](int step, int steps) {
        const double f =
            (view + (pair + static_cast<double>(step) / steps) / 2.0) / n;
        progress.Show(fmt::format("{}  step {}/{}", label, step, steps), f);
      };
      RunStereo(capture, work, stage);
      t.skipped = false;
      dirty = true;
    }
    for (const Camera& c : rig.cameras) {
      for (const char* kind : {"depth", "confidence"}) {
        const fs::path from = stereo_dir / kind / (c.name + ".tiff");
        if (fs::exists(from)) CopyAtomic(from, out / kind / (c.name + ".tiff"));
      }
    }
    finish(t, start);
  }

  // 3. Fusion.
  result.mesh_path = out / "mesh.ply";
  const TriangleMesh coarse_mesh = ReadMesh(out / "coarse.ply");
  TriangleMesh mesh;
  {
    progress.Stage(3, 3, "fusion (points, non-rigid ICP, Poisson)");
    const auto start = Clock::now();
    StageTiming t{"fusion", 0, true};
    if (dirty || !fs::exists(result.mesh_path)) {
      std::error_code ec;
      fs::remove(result.mesh_path, ec);
      const ViewInputs in = LoadViewInputs(capture, out);
      if (NoViewRefined(stereo_dir)) {
        // Re-fusing the coarse depths could only lose detail.
        LogWarning(
            "no view has a stereo partner: the final mesh is the coarse mesh, "
            "coloured from the images");
        mesh = coarse_mesh;
        ColorFromViews(mesh, rig.cameras, in.depths, in.images);
      } else {
        FuseReport report;
        mesh = FuseViews(
            rig.cameras, in.depths, in.confidences, in.images, coarse_mesh,
            options.fuse, [&](const std::string& s) { progress.Show(s, -1); },
            &report);
      }
      WriteMesh(result.mesh_path, mesh);
      t.skipped = false;
    } else {
      mesh = ReadMesh(result.mesh_path);
    }
    finish(t, start);
  }
  progress.Finish();

  // Evaluation against the ground truth, when the capture has it.
  nlohmann::json metrics_json;
  if (fs::exists(capture.GtMeshPath())) {
    LogInfo("evaluating against {}", capture.GtMeshPath().string());
    const TriangleMesh gt = ReadMesh(capture.GtMeshPath());
    result.coarse_metrics = EvaluateMesh(coarse_mesh, gt, options.eval);
    result.mesh_metrics = EvaluateMesh(mesh, gt, options.eval);
    metrics_json = {{"coarse", result.coarse_metrics->ToJson()},
                    {"mesh", result.mesh_metrics->ToJson()}};
    if (fs::exists(out / "hull.ply")) {
      result.hull_metrics =
          EvaluateMesh(ReadMesh(out / "hull.ply"), gt, options.eval);
      metrics_json["hull"] = result.hull_metrics->ToJson();
    }
    WriteFileAtomic(out / "metrics.json", metrics_json.dump(2) + "\n");
  }
  result.peak_memory_mib = PeakMemoryMiB();
  nlohmann::json timings = {{"stages", nlohmann::json::array()},
                            {"total_s", Seconds(total_start)},
                            {"peak_memory_mib", result.peak_memory_mib},
                            {"steps", options.steps},
                            {"method", method_name},
                            {"model", model_path}};
  for (const StageTiming& t : result.stages)
    timings["stages"].push_back(
        {{"name", t.name}, {"seconds", t.seconds}, {"skipped", t.skipped}});
  // The coarse stage's parts (hull, matching, meshing, maps), as it ran.
  if (fs::exists(work / "coarse.json")) {
    const auto info =
        nlohmann::json::parse(ReadFile(work / "coarse.json"), nullptr, false);
    if (!info.is_discarded() && info.contains("seconds"))
      timings["coarse_parts"] = info["seconds"];
  }
  WriteFileAtomic(out / "timings.json", timings.dump(2) + "\n");

  if (options.report) {
    LogInfo("writing the report");
    ReportInputs in;
    in.capture = &capture;
    in.out = out;
    in.work = work;
    in.mesh = &mesh;
    in.coarse = &coarse_mesh;
    in.coarse_metrics = result.coarse_metrics;
    in.hull_metrics = result.hull_metrics;
    in.mesh_metrics = result.mesh_metrics;
    in.timings = timings;
    if (fs::exists(stereo_dir / "stereo.json"))
      in.stereo = nlohmann::json::parse(ReadFile(stereo_dir / "stereo.json"),
                                        nullptr, false);
    result.report_path = WriteReport(in);
  }
  return result;
}

}  // namespace diffustereo
