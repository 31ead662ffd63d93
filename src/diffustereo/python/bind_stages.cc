// The stages: coarse, stereo, fuse, fit_body, reconstruct, eval_stereo. Each
// runs with the GIL released (LongWork) and returns its outputs as arrays;
// the working files stay in the directory given, as the CLI leaves them.
#include <pybind11/eigen.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include "diffustereo/coarse/body_prior.h"
#include "diffustereo/coarse/coarse_stage.h"
#include "diffustereo/io/image.h"
#include "diffustereo/io/mesh_io.h"
#include "diffustereo/pipeline/reconstruct.h"
#include "diffustereo/python/arrays.h"
#include "diffustereo/python/bindings.h"
#include "diffustereo/python/work.h"
#include "diffustereo/stereo/stereo_eval.h"
#include "diffustereo/stereo/stereo_stage.h"
#include "diffustereo/util/data_dir.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"

namespace diffustereo::python {

namespace {

namespace fs = std::filesystem;

// Per-view maps of a stage, by camera name (empty Mat: the view has none).
struct ViewMaps {
  std::vector<std::string> names;
  std::vector<cv::Mat> maps;
};

ViewMaps ReadViewMaps(const Rig& rig, const fs::path& dir) {
  ViewMaps out;
  for (const Camera& c : rig.cameras) {
    out.names.push_back(c.name);
    const fs::path path = dir / (c.name + ".tiff");
    out.maps.push_back(fs::exists(path) ? ReadFloatMap(path) : cv::Mat());
  }
  return out;
}

nlohmann::json ReadJsonIfThere(const fs::path& path) {
  if (!fs::exists(path)) return nullptr;
  return nlohmann::json::parse(ReadFile(path), nullptr, false);
}

py::list MapsToPy(const ViewMaps& maps) {
  py::list out;
  for (const cv::Mat& map : maps.maps)
    out.append(map.empty() ? py::object(py::none())
                           : py::object(ArrayFromMat(map)));
  return out;
}

struct CoarseOutput {
  TriangleMesh mesh;
  ViewMaps depths;
  nlohmann::json info;
  fs::path workdir;
  std::optional<std::vector<Camera>> refined_cameras;
};

struct StereoOutput {
  ViewMaps depths, confidences;
  nlohmann::json info;
  fs::path dir;
  std::vector<Camera> cameras;  // that the depths obey
};

struct BodyFitOutput {
  bool used = false;
  std::string reason;
  double outside_share = 0, median_distance_m = 0, near_share = 0, seconds = 0;
  double self_penetration_share = 0;
  TriangleMesh body, clothed;
  nlohmann::json params;
};

struct ReconstructOutput {
  ReconstructResult result;
  TriangleMesh mesh;
};

py::object MetricsToPy(const std::optional<MeshMetrics>& m) {
  if (!m) return py::none();
  return PyFromJson(m->ToJson());
}

void BindResults(py::module_& m) {
  py::class_<CoarseOutput>(m, "CoarseResult", "What the coarse stage made.")
      .def_readonly("mesh", &CoarseOutput::mesh, "The coarse mesh")
      .def_property_readonly(
          "depths", [](const CoarseOutput& o) { return MapsToPy(o.depths); },
          "Coarse depth per view (H x W float32, camera-z m, 0 = none)")
      .def_property_readonly(
          "info", [](const CoarseOutput& o) { return PyFromJson(o.info); },
          "coarse.json: source, timings, matching statistics, body fit")
      .def_readonly("workdir", &CoarseOutput::workdir)
      .def_readonly("refined_cameras", &CoarseOutput::refined_cameras,
                    "The cameras as the images refined them, or None");
  py::class_<StereoOutput>(m, "StereoResult", "What the stereo stage made.")
      .def_property_readonly(
          "depths", [](const StereoOutput& o) { return MapsToPy(o.depths); },
          "Refined depth per view (H x W float32, 0 = none), None if absent")
      .def_property_readonly(
          "confidences",
          [](const StereoOutput& o) { return MapsToPy(o.confidences); },
          "Confidence per view in [0, 1] (0: kept the coarse depth)")
      .def_property_readonly(
          "info", [](const StereoOutput& o) { return PyFromJson(o.info); },
          "stereo.json: method, steps, pairs, timings")
      .def_readonly("dir", &StereoOutput::dir)
      .def_readonly("cameras", &StereoOutput::cameras,
                    "The undistorted cameras the depths obey: the coarse "
                    "stage's refined rig when it kept one (pass them to "
                    "fuse)");
  py::class_<BodyFitOutput>(m, "BodyFitResult", "The body model fit.")
      .def_readonly("used", &BodyFitOutput::used,
                    "Good enough to act as the coarse stage's prior")
      .def_readonly("reason", &BodyFitOutput::reason, "Why not, when not used")
      .def_readonly("outside_share", &BodyFitOutput::outside_share,
                    "Share of the body's pixels outside the masks")
      .def_readonly("median_distance_m", &BodyFitOutput::median_distance_m)
      .def_readonly("near_share", &BodyFitOutput::near_share)
      .def_readonly("self_penetration_share",
                    &BodyFitOutput::self_penetration_share,
                    "Share of the body's vertices inside another part of it")
      .def_readonly("seconds", &BodyFitOutput::seconds)
      .def_readonly("body", &BodyFitOutput::body, "The fitted body mesh")
      .def_readonly("clothed", &BodyFitOutput::clothed,
                    "The body offset out to the matched surface")
      .def_property_readonly(
          "params", [](const BodyFitOutput& o) { return PyFromJson(o.params); },
          "body.json: pose, shape, joints");
  py::class_<ReconstructOutput>(m, "ReconstructResult",
                                "What reconstruct made (files in OUT).")
      .def_readonly("mesh", &ReconstructOutput::mesh, "The final mesh")
      .def_property_readonly(
          "mesh_path",
          [](const ReconstructOutput& o) { return o.result.mesh_path; })
      .def_property_readonly("report_path",
                             [](const ReconstructOutput& o) -> py::object {
                               if (o.result.report_path.empty())
                                 return py::none();
                               return py::cast(o.result.report_path);
                             })
      .def_property_readonly(
          "stages",
          [](const ReconstructOutput& o) {
            py::list out;
            for (const StageTiming& t : o.result.stages) {
              py::dict d;
              d["name"] = t.name;
              d["seconds"] = t.seconds;
              d["skipped"] = t.skipped;
              out.append(d);
            }
            return out;
          },
          "Per stage: name, seconds, skipped (already done)")
      .def_property_readonly(
          "peak_memory_mib",
          [](const ReconstructOutput& o) { return o.result.peak_memory_mib; })
      .def_property_readonly(
          "metrics",
          [](const ReconstructOutput& o) -> py::object {
            if (!o.result.mesh_metrics) return py::none();
            py::dict d;
            d["hull"] = MetricsToPy(o.result.hull_metrics);
            d["coarse"] = MetricsToPy(o.result.coarse_metrics);
            d["mesh"] = MetricsToPy(o.result.mesh_metrics);
            return py::object(d);
          },
          "Against the capture's gt/mesh.ply: dicts for hull, coarse and "
          "mesh (the final), or None without ground truth");
}

std::string DefaultModel(StereoMethod method, const std::string& given) {
  if (!given.empty()) return given;
  if (method != StereoMethod::kDiffusion && method != StereoMethod::kNoDiff)
    return {};
  return (ModelsDir() / (std::string(StereoMethodName(method)) + ".dsm"))
      .string();
}

CoarseOutput RunCoarseStage(const Capture& capture, const fs::path& workdir,
                            CoarseOptions options, const py::object& progress) {
  options.Check();
  LongWork work;
  const ProgressFn report = work.Progress(progress);
  if (report)
    options.progress = [report](const std::string& s) { report(s, -1); };
  return work.Run([&] {
    CoarseOutput out;
    CoarseResult result = RunCoarse(capture, workdir, options);
    out.mesh = std::move(result.mesh);
    out.depths = ReadViewMaps(result.rig, workdir / "depth");
    out.info = ReadJsonIfThere(workdir / "coarse.json");
    out.workdir = workdir;
    // The rig RunCoarse used, rather than its file read back.
    if (out.info.is_object() && out.info.value("depth_rig", "") == "refined")
      out.refined_cameras = result.rig.cameras;
    return out;
  });
}

StereoOutput RunStereoStage(const Capture& capture, const fs::path& workdir,
                            StereoStageOptions options,
                            const py::object& progress) {
  options.model_path = DefaultModel(options.method, options.model_path);
  options.Check();
  LongWork work;
  const ProgressFn report = work.Progress(progress);
  if (report) {
    options.progress = [report](const std::string& s) { report(s, -1); };
    options.inference.on_step = [report](int step, int steps) {
      report(fmt::format("step {}/{}", step, steps),
             static_cast<double>(step) / steps);
    };
  }
  return work.Run([&] {
    RunStereo(capture, workdir, options);
    StereoOutput out;
    out.dir = StereoDir(workdir, options.method);
    Capture used = capture;
    UseRefinedRig(RefinedCamerasPath(workdir), &used);
    const Rig rig = used.UndistortedRig();
    out.cameras = rig.cameras;
    out.depths = ReadViewMaps(rig, out.dir / "depth");
    out.confidences = ReadViewMaps(rig, out.dir / "confidence");
    out.info = ReadJsonIfThere(out.dir / "stereo.json");
    return out;
  });
}

// Per view: an array (converted), or None (an empty Mat).
std::vector<cv::Mat> MapsFromPy(const py::object& list, size_t n,
                                const Rig& rig, const char* what) {
  std::vector<cv::Mat> out(n);
  if (list.is_none()) return out;
  const py::sequence seq = list.cast<py::sequence>();
  if (seq.size() != n) Fail("fuse: {} {} for {} cameras", seq.size(), what, n);
  for (size_t i = 0; i < n; ++i) {
    if (seq[i].is_none()) continue;
    const Camera& c = rig.cameras[i];
    out[i] = FloatMapFromArray(seq[i], fmt::format("{} of {}", what, c.name));
    if (out[i].cols != c.width || out[i].rows != c.height)
      Fail("fuse: {} of {} is {}x{}, the camera {}x{}", what, c.name,
           out[i].cols, out[i].rows, c.width, c.height);
  }
  return out;
}

// The refined rig that depths in `dir` obey, where the coarse stage left
// one: beside them (a reconstruct output) or in the work directory of a
// stereo output (WORK/stereo/METHOD).
fs::path RefinedRigBeside(const fs::path& dir) {
  const fs::path beside = dir / "cameras_refined.json";
  if (fs::exists(beside)) return beside;
  fs::path whole = fs::absolute(dir).lexically_normal();
  if (whole.filename().empty()) whole = whole.parent_path();  // "a/b/"
  const fs::path parent = whole.parent_path();
  return parent.filename() == "stereo"
             ? RefinedCamerasPath(parent.parent_path())
             : beside;
}

py::tuple RunFuse(const Capture& given, const py::object& depths,
                  const py::object& confidences, const TriangleMesh& coarse,
                  const FuseOptions& options, const py::object& depth_dir,
                  const py::object& cameras, const py::object& progress) {
  options.Check();
  Capture capture = given;
  if (!cameras.is_none()) {
    Rig rig;
    rig.cameras = cameras.cast<std::vector<Camera>>();
    SetRefinedRig(rig, "fuse: cameras", &capture);
  } else if (!depth_dir.is_none()) {
    UseRefinedRig(RefinedRigBeside(depth_dir.cast<fs::path>()), &capture);
  }
  const Rig rig = capture.UndistortedRig();
  const size_t n = rig.cameras.size();
  ViewInputs in;
  if (!depth_dir.is_none()) {
    if (!depths.is_none())
      Fail("fuse: give either depths or depth_dir, not both");
    in = LoadViewInputs(capture, depth_dir.cast<fs::path>());
  } else {
    if (depths.is_none()) Fail("fuse: no depths (a list, one per camera)");
    in.depths = MapsFromPy(depths, n, rig, "depth");
    in.confidences = MapsFromPy(confidences, n, rig, "confidence");
    for (size_t i = 0; i < n; ++i)
      in.images.push_back(capture.LoadImage(static_cast<int>(i)));
  }
  LongWork work;
  const ProgressFn report = work.Progress(progress);
  FuseReport fuse_report;
  TriangleMesh mesh = work.Run([&] {
    return FuseViews(
        rig.cameras, in.depths, in.confidences, in.images, coarse, options,
        report ? std::function<void(const std::string&)>(
                     [report](const std::string& s) { report(s, -1); })
               : std::function<void(const std::string&)>(),
        &fuse_report);
  });
  py::dict info;
  info["view_points"] = fuse_report.view_points;
  info["completion_points"] = fuse_report.completion_points;
  info["points_s"] = fuse_report.points_s;
  info["icp_s"] = fuse_report.icp_s;
  info["poisson_s"] = fuse_report.poisson_s;
  return py::make_tuple(std::move(mesh), info);
}

BodyFitOutput RunFitBody(const Capture& given, const fs::path& workdir,
                         const BodyPriorOptions& options,
                         const py::object& progress) {
  options.Check();
  LongWork work;
  const ProgressFn report = work.Progress(progress);
  return work.Run([&] {
    // The matches obey the rig the coarse stage used.
    Capture capture = given;
    UseRefinedRig(RefinedCamerasPath(workdir), &capture);
    const Rig rig = capture.UndistortedRig();
    const MvsResult match = ReadCoarseMatches(rig, workdir);
    std::vector<cv::Mat> masks;
    for (size_t i = 0; i < rig.cameras.size(); ++i)
      masks.push_back(capture.LoadMask(static_cast<int>(i)));
    fs::path hull_path = workdir / "hull.ply";
    if (!fs::exists(hull_path)) hull_path = workdir / "coarse.ply";
    const BodyPrior prior =
        FitBodyPrior(rig, masks, match, ReadMesh(hull_path), options,
                     [report](const std::string& s) {
                       if (report) report(s, -1);
                     });
    WriteBodyPrior(workdir, prior, options);
    BodyFitOutput out;
    const BodyFit& f = prior.fit;
    out.used = f.used;
    out.reason = f.reason;
    out.outside_share = f.outside_share;
    out.median_distance_m = f.median_distance_m;
    out.near_share = f.near_share;
    out.self_penetration_share = f.self_penetration_share;
    out.seconds = f.seconds;
    out.body = RemoveUnreferencedVertices(f.body.mesh);
    out.clothed = prior.clothed.mesh;
    out.params = ReadJsonIfThere(workdir / "body.json");
    return out;
  });
}

ReconstructOutput RunReconstruct(const Capture& capture, const fs::path& out,
                                 ReconstructOptions options,
                                 const py::object& progress) {
  options.Check();
  LongWork work;
  const ProgressFn report = work.Progress(progress);
  if (report) options.progress = report;
  return work.Run([&] {
    ReconstructOutput o;
    o.result = Reconstruct(capture, out, options);
    o.mesh = ReadMesh(o.result.mesh_path);
    return o;
  });
}

}  // namespace

void BindStages(py::module_& m) {
  BindResults(m);
  m.def("_coarse", &RunCoarseStage, py::arg("capture"), py::arg("workdir"),
        py::arg("options"), py::arg("progress"));
  m.def("_stereo", &RunStereoStage, py::arg("capture"), py::arg("workdir"),
        py::arg("options"), py::arg("progress"));
  m.def("_fuse", &RunFuse, py::arg("capture"), py::arg("depths"),
        py::arg("confidences"), py::arg("coarse"), py::arg("options"),
        py::arg("depth_dir"), py::arg("cameras"), py::arg("progress"));
  m.def("_fit_body", &RunFitBody, py::arg("capture"), py::arg("workdir"),
        py::arg("options"), py::arg("progress"));
  m.def("_reconstruct", &RunReconstruct, py::arg("capture"), py::arg("out"),
        py::arg("options"), py::arg("progress"));
  m.def(
      "_eval_stereo",
      [](StereoEvalOptions options, const py::object& progress) {
        LongWork work;
        const ProgressFn report = work.Progress(progress);
        if (report)
          options.progress = [report](const std::string& s) { report(s, -1); };
        const nlohmann::json result =
            work.Run([&] { return EvaluateStereo(options); });
        return PyFromJson(result);
      },
      py::arg("options"), py::arg("progress"));
}

}  // namespace diffustereo::python
