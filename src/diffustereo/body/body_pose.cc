#include "diffustereo/body/body_pose.h"

#include <algorithm>

#include "diffustereo/geometry/winding_number.h"
#include "diffustereo/util/error.h"

namespace diffustereo {

PosedBody PoseBody(const BodyModel& model, const BodyParams& params) {
  const MatrixX3dR rest = model.Shape(MacroTargetWeights(params.macros));
  std::vector<Eigen::Matrix3d> rotation = params.bone_rotation;
  if (rotation.empty())
    rotation.assign(model.bones().size(), Eigen::Matrix3d::Identity());
  DS_CHECK(rotation.size() == model.bones().size());
  const std::vector<Eigen::Isometry3d> global =
      model.BoneTransforms(rest, rotation);
  const Eigen::Matrix3d sR = params.scale * params.R;
  PosedBody out;
  out.mesh.faces = model.base().faces;
  out.mesh.vertices.resize(rest.rows(), 3);
  for (int v = 0; v < rest.rows(); ++v)
    out.mesh.vertices.row(v) =
        (sR * model.SkinVertex(rest, v, global) + params.t).transpose();
  out.bone_heads.resize(model.bones().size(), 3);
  for (size_t b = 0; b < model.bones().size(); ++b)
    out.bone_heads.row(b) =
        (sR * (global[b] * model.BoneHead(rest, static_cast<int>(b))) +
         params.t)
            .transpose();
  return out;
}

double SelfPenetrationShare(const PosedBody& body, int samples,
                            int num_threads) {
  // The surface's vertices in index order (helper vertices are unreferenced).
  std::vector<int> vertices;
  RemoveUnreferencedVertices(body.mesh, &vertices);
  std::sort(vertices.begin(), vertices.end());
  if (vertices.empty() || samples <= 0) return 0;
  const size_t step =
      std::max<size_t>(1, vertices.size() / static_cast<size_t>(samples));
  MatrixX3dR points((vertices.size() + step - 1) / step, 3);
  for (size_t i = 0, k = 0; i < vertices.size(); i += step, ++k)
    points.row(k) = body.mesh.vertices.row(vertices[i]);
  const Eigen::VectorXd w = WindingNumbers(body.mesh, points, num_threads);
  return static_cast<double>((w.array() > 1.2).count()) / w.size();
}

const std::vector<std::string>& ScoredJoints() {
  static const std::vector<std::string> kJoints = {
      "root",         "spine03",      "neck01",       "head",
      "upperarm01.L", "upperarm01.R", "lowerarm01.L", "lowerarm01.R",
      "wrist.L",      "wrist.R",      "upperleg01.L", "upperleg01.R",
      "lowerleg01.L", "lowerleg01.R", "foot.L",       "foot.R"};
  return kJoints;
}

bool IsExtremityJoint(const std::string& bone) {
  return bone.rfind("wrist.", 0) == 0 || bone.rfind("foot.", 0) == 0;
}

}  // namespace diffustereo
