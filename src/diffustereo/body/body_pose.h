// A shaped and posed body in a world frame, and its joints there.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "diffustereo/body/body_model.h"
#include "diffustereo/body/macros.h"
#include "diffustereo/geometry/mesh.h"

namespace diffustereo {

// world point = scale * R * (skinned model point) + t.
struct BodyParams {
  BodyMacros macros;
  // #bones local rotations (rest-pose axes, BodyModel::Pose); empty = rest.
  std::vector<Eigen::Matrix3d> bone_rotation;
  double scale = 0.1;  // metres per model unit (decimetres)
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
};

struct PosedBody {
  // The body faces over all base vertices (world frame, metres); helper
  // vertices stay in `vertices`, unreferenced.
  TriangleMesh mesh;
  MatrixX3dR bone_heads;  // #bones x 3, world frame, metres
};

PosedBody PoseBody(const BodyModel& model, const BodyParams& params);

// Share of the body's surface vertices (every (#V / samples)-th, rounded down)
// that lie inside another part of the body, by winding number (3/2 there,
// 1/2 on the surface elsewhere): a limb through the torso. The poses a
// person takes stay near 0 (the skin of a bent elbow or knee touches, it
// does not pass through).
double SelfPenetrationShare(const PosedBody& body, int samples = 1500,
                            int num_threads = 0);

// The joints scored by eval-body: the heads of these bones (shoulders,
// elbows, wrists, hips, knees, ankles, pelvis, chest, neck, head).
const std::vector<std::string>& ScoredJoints();
bool IsExtremityJoint(const std::string& bone);  // wrists and ankles

}  // namespace diffustereo
