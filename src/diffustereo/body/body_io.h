// Body files: body.json (pose, shape, joints in the rig's world frame and
// metres, fit quality), body.bvh (the pose on the MakeHuman skeleton, for
// Blender and other animation tools), and the joint errors of a fit.
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <string>

#include "diffustereo/body/body_fit.h"
#include "diffustereo/body/body_model.h"
#include "diffustereo/body/body_pose.h"

namespace diffustereo {

// Macros, scale, R, t, the fitted bones' local rotations (axis-angle,
// degrees) and every bone's head position ("joints", metres).
nlohmann::json BodyJson(const BodyModel& model, const BodyParams& params);
// BodyJson plus the fit's quality and whether it is used.
nlohmann::json BodyFitJson(const BodyModel& model, const BodyFit& fit);

// The "joints" of a body.json: bone name -> head position (metres). Throws
// Error naming the file when it is missing or malformed.
std::map<std::string, Eigen::Vector3d> ReadBodyJoints(
    const std::filesystem::path& path);

// The pose and shape of a body.json (BodyJson's fields). Throws Error
// naming the file when it is missing or malformed or names unknown bones.
BodyParams ReadBodyParams(const std::filesystem::path& path,
                          const BodyModel& model);

// One frame of BVH: the full skeleton with rest offsets in metres, the
// root's position and every bone's rotation (ZXY Euler, degrees), in the
// world frame of `params`. Written atomically.
void WriteBodyBvh(const std::filesystem::path& path, const BodyModel& model,
                  const BodyParams& params);

struct BodyJointErrors {
  std::map<std::string, double> joint_mm;  // per scored joint
  double mean_mm = 0;                      // over ScoredJoints()
  double extremity_mm = 0;                 // mean over wrists and ankles
  double max_mm = 0;
};
// Throws Error when a scored joint is missing from either set.
BodyJointErrors CompareJoints(
    const std::map<std::string, Eigen::Vector3d>& fitted,
    const std::map<std::string, Eigen::Vector3d>& truth);

}  // namespace diffustereo
