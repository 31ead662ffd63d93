// Camera pose accuracy against a true rig: the estimated rig is first
// brought onto the true one by the similarity (rotation, translation,
// scale) that best aligns the camera centres, since images fix a rig only
// up to one.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "diffustereo/geometry/rig.h"

namespace diffustereo {

struct CameraPoseError {
  std::string name;
  double rotation_deg = 0;   // angle of R_est_aligned * R_true^T
  double center_mm = 0;      // distance of the aligned centres
  double focal_percent = 0;  // |f_est / f_true - 1|, x focal length
  double principal_px = 0;   // distance of the principal points
};

struct RigMetrics {
  std::vector<CameraPoseError> cameras;  // in the true rig's order
  double mean_rotation_deg = 0, mean_center_mm = 0;
  double max_rotation_deg = 0, max_center_mm = 0;
  double mean_focal_percent = 0, max_focal_percent = 0;
  double mean_principal_px = 0, max_principal_px = 0;
  double scale = 1;  // of the alignment (estimated -> true)
  // The alignment itself, x_true = T x_est (homogeneous; its scale `scale`):
  // what moves a reconstruction in the estimated frame onto the truth.
  Eigen::Matrix4d true_from_estimated = Eigen::Matrix4d::Identity();
  nlohmann::json ToJson() const;
};

// Cameras are matched by name; throws Error when a true camera has no
// estimate or there are fewer than 3 (the alignment needs them).
RigMetrics EvaluateRig(const Rig& estimated, const Rig& truth);

}  // namespace diffustereo
