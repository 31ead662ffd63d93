#include "diffustereo/eval/rig_metrics.h"

#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>

#include "diffustereo/util/error.h"

namespace diffustereo {

nlohmann::json RigMetrics::ToJson() const {
  nlohmann::json per_camera = nlohmann::json::array();
  for (const CameraPoseError& c : cameras)
    per_camera.push_back({{"name", c.name},
                          {"rotation_deg", c.rotation_deg},
                          {"center_mm", c.center_mm},
                          {"focal_percent", c.focal_percent},
                          {"principal_px", c.principal_px}});
  nlohmann::json rows = nlohmann::json::array();
  for (int r = 0; r < 4; ++r)
    rows.push_back({true_from_estimated(r, 0), true_from_estimated(r, 1),
                    true_from_estimated(r, 2), true_from_estimated(r, 3)});
  return {{"mean_rotation_deg", mean_rotation_deg},
          {"mean_center_mm", mean_center_mm},
          {"max_rotation_deg", max_rotation_deg},
          {"max_center_mm", max_center_mm},
          {"mean_focal_percent", mean_focal_percent},
          {"max_focal_percent", max_focal_percent},
          {"mean_principal_px", mean_principal_px},
          {"max_principal_px", max_principal_px},
          {"scale", scale},
          {"true_from_estimated", rows},
          {"cameras", per_camera}};
}

RigMetrics EvaluateRig(const Rig& estimated, const Rig& truth) {
  const int n = static_cast<int>(truth.cameras.size());
  if (n < 3) Fail("eval-rig: {} true cameras; the alignment needs 3", n);
  std::vector<const Camera*> est(n);
  Eigen::Matrix3Xd ce(3, n), ct(3, n);
  for (int i = 0; i < n; ++i) {
    const int j = estimated.Find(truth.cameras[i].name);
    if (j < 0)
      Fail("eval-rig: camera '{}' has no estimate", truth.cameras[i].name);
    est[i] = &estimated.cameras[j];
    ce.col(i) = est[i]->Center();
    ct.col(i) = truth.cameras[i].Center();
  }
  // Umeyama: true ~ s A est + b.
  const Eigen::Matrix4d T = Eigen::umeyama(ce, ct, true);
  const Eigen::Matrix3d sA = T.topLeftCorner<3, 3>();
  const double s = std::cbrt(sA.determinant());
  const Eigen::Matrix3d A = sA / s;
  RigMetrics out;
  out.scale = s;
  out.true_from_estimated = T;
  for (int i = 0; i < n; ++i) {
    CameraPoseError e;
    e.name = truth.cameras[i].name;
    const Eigen::Vector3d c = sA * ce.col(i) + T.topRightCorner<3, 1>();
    e.center_mm = 1e3 * (c - ct.col(i)).norm();
    // x_cam = R_est (A^T (X - b) / s ...): the aligned rotation is R_est A^T.
    const Eigen::Matrix3d dR =
        est[i]->R * A.transpose() * truth.cameras[i].R.transpose();
    e.rotation_deg = Eigen::AngleAxisd(dR).angle() * 180 / M_PI;
    const Camera& t = truth.cameras[i];
    e.focal_percent = 100 * std::abs(est[i]->K(0, 0) / t.K(0, 0) - 1);
    e.principal_px =
        (est[i]->K.block<2, 1>(0, 2) - t.K.block<2, 1>(0, 2)).norm();
    out.mean_focal_percent += e.focal_percent / n;
    out.max_focal_percent = std::max(out.max_focal_percent, e.focal_percent);
    out.mean_principal_px += e.principal_px / n;
    out.max_principal_px = std::max(out.max_principal_px, e.principal_px);
    out.mean_rotation_deg += e.rotation_deg / n;
    out.mean_center_mm += e.center_mm / n;
    out.max_rotation_deg = std::max(out.max_rotation_deg, e.rotation_deg);
    out.max_center_mm = std::max(out.max_center_mm, e.center_mm);
    out.cameras.push_back(e);
  }
  return out;
}

}  // namespace diffustereo
