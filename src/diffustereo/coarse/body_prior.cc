#include "diffustereo/coarse/body_prior.h"

#include <map>
#include <memory>
#include <mutex>

#include "diffustereo/body/body_io.h"
#include "diffustereo/fusion/fusion.h"
#include "diffustereo/geometry/point_grid.h"
#include "diffustereo/io/image.h"
#include "diffustereo/io/mesh_io.h"
#include "diffustereo/util/data_dir.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/log.h"
#include "diffustereo/util/threads.h"

namespace diffustereo {

namespace fs = std::filesystem;

void BodyPriorOptions::Check() const {
  fit.Check();
  clothed.Check();
  if (!(gap_m > 0 && hull_beyond_body_m > 0))
    Fail("body prior: gap and hull distance must be positive");
}

namespace {

const BodyModel& LoadModel(const BodyPriorOptions& options) {
  // Loaded once per process and directory (parsing takes about a second).
  static std::mutex mutex;
  static std::map<std::string, std::unique_ptr<BodyModel>> models;
  const fs::path dir = options.model_dir.empty() ? DataDir() / "makehuman"
                                                 : fs::path(options.model_dir);
  std::lock_guard<std::mutex> lock(mutex);
  auto& slot = models[dir.string()];
  if (!slot) slot = std::make_unique<BodyModel>(BodyModel::Load(dir));
  return *slot;
}

}  // namespace

void MatchedPoints(const MvsResult& match, MatrixX3dR* points,
                   MatrixX3dR* normals) {
  DepthPointsOptions o;
  o.erode_px = 1;
  o.min_confidence = 0;
  OrientedPoints all;
  for (size_t v = 0; v < match.cameras.size(); ++v)
    all.Append(DepthToPoints(match.cameras[v], match.depth_m[v], {}, {}, o));
  *points = all.points;
  *normals = all.normals;
}

BodyPrior FitBodyPrior(
    const Rig& rig, const std::vector<cv::Mat>& masks, const MvsResult& match,
    const TriangleMesh& hull, const BodyPriorOptions& options,
    const std::function<void(const std::string&)>& progress) {
  options.Check();
  const BodyModel& model = LoadModel(options);
  BodyFitInput input;
  input.cameras = rig.cameras;
  input.masks = masks;
  MatchedPoints(match, &input.points, &input.normals);
  input.extent = hull.vertices;
  input.up = ComputeRingLayout(rig).up;
  BodyPrior prior;
  prior.matched_points = input.points;
  if (input.points.rows() < 20) {
    prior.fit.reason = "too few consistent matches to fit a body to";
    LogWarning("body prior not used: {}", prior.fit.reason);
    return prior;
  }
  if (!options.given_body.empty()) {
    prior.fit.params = ReadBodyParams(options.given_body, model);
    prior.fit.body = PoseBody(model, prior.fit.params);
    prior.fit.used = true;
    prior.fit.points = static_cast<int>(input.points.rows());
  } else {
    BodyFitOptions fit = options.fit;
    fit.progress = progress;
    prior.fit = FitBody(model, input, fit);
  }
  if (!prior.fit.used) {
    LogWarning("body prior not used: {}", prior.fit.reason);
    return prior;
  }
  prior.clothed = MakeClothedBody(prior.fit.body.mesh, input.points,
                                  input.normals, options.clothed);
  return prior;
}

TriangleMesh UnseenBodyPart(const BodyPrior& prior, double gap_m) {
  const PointGrid grid(prior.matched_points, gap_m);
  const ClothedBody& clothed = prior.clothed;
  const TriangleMesh& mesh = clothed.mesh;
  std::vector<char> keep(mesh.NumFaces(), 0);
  ParallelFor(mesh.NumFaces(), [&](int64_t f) {
    const Eigen::Vector3d c = (mesh.vertices.row(mesh.faces(f, 0)) +
                               mesh.vertices.row(mesh.faces(f, 1)) +
                               mesh.vertices.row(mesh.faces(f, 2)))
                                  .transpose() /
                              3.0;
    keep[f] = !grid.AnyWithin(c, gap_m);
  });
  TriangleMesh part = mesh;
  int kept = 0;
  for (int f = 0; f < mesh.NumFaces(); ++f)
    if (keep[f]) part.faces.row(kept++) = mesh.faces.row(f);
  part.faces.conservativeResize(kept, 3);
  return RemoveUnreferencedVertices(part);
}

MvsResult ReadCoarseMatches(const Rig& rig, const fs::path& workdir) {
  MvsResult match;
  for (const Camera& camera : rig.cameras) {
    const fs::path path = workdir / "mvs" / "depth" / (camera.name + ".tiff");
    if (!fs::exists(path))
      Fail(
          "{}: missing; run `coarse` (method mvs) on the capture into {} "
          "first",
          path.string(), workdir.string());
    const cv::Mat depth = ReadFloatMap(path);
    const double scale = static_cast<double>(depth.cols) / camera.width;
    const Camera scaled = ScaledCamera(camera, scale);
    if (scaled.height != depth.rows)
      Fail("{}: {}x{} does not match camera '{}' ({}x{}) at any scale",
           path.string(), depth.cols, depth.rows, camera.name, camera.width,
           camera.height);
    match.cameras.push_back(scaled);
    match.depth_m.push_back(depth);
  }
  return match;
}

void WriteBodyPrior(const fs::path& dir, const BodyPrior& prior,
                    const BodyPriorOptions& options) {
  const BodyModel& model = LoadModel(options);
  WriteFileAtomic(dir / "body.json",
                  BodyFitJson(model, prior.fit).dump(2) + "\n");
  if (prior.fit.body.mesh.NumFaces() == 0) return;
  WriteMesh(dir / "body.ply", RemoveUnreferencedVertices(prior.fit.body.mesh));
  WriteBodyBvh(dir / "body.bvh", model, prior.fit.params);
  if (prior.clothed.mesh.NumFaces() > 0)
    WriteMesh(dir / "clothed_body.ply", prior.clothed.mesh);
}

}  // namespace diffustereo
