#include "diffustereo/eval/rig_metrics.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <string>

#include "diffustereo/util/error.h"

namespace diffustereo {
namespace {

// 8 cameras on a 2.5 m ring at 1.5 m height, looking at the origin.
Rig Ring() {
  Rig rig;
  for (int i = 0; i < 8; ++i) {
    const double a = 2 * M_PI * i / 8;
    const Eigen::Vector3d center(2.5 * std::sin(a), 1.5, 2.5 * std::cos(a));
    const Eigen::Vector3d z = -center.normalized();
    const Eigen::Vector3d x = Eigen::Vector3d::UnitY().cross(z).normalized();
    const Eigen::Vector3d y = z.cross(x);
    Camera c;
    c.name = "cam0" + std::to_string(i);
    c.width = c.height = 1024;
    c.K << 1200, 0, 511.5, 0, 1200, 511.5, 0, 0, 1;
    c.R.row(0) = x.transpose();
    c.R.row(1) = y.transpose();
    c.R.row(2) = z.transpose();
    c.t = -c.R * center;
    rig.cameras.push_back(c);
  }
  return rig;
}

// The same rig in another world frame: world' = s Q world + b.
Rig Transformed(const Rig& rig, double s, const Eigen::Matrix3d& Q,
                const Eigen::Vector3d& b) {
  Rig out = rig;
  for (Camera& c : out.cameras) {
    const Eigen::Vector3d center = s * Q * c.Center() + b;
    c.R = c.R * Q.transpose();
    c.t = -c.R * center;
  }
  return out;
}

TEST(RigMetrics, ASimilarityCostsNothingAndOneTurnedCameraIsNamed) {
  const Rig truth = Ring();
  const Eigen::Matrix3d Q =
      Eigen::AngleAxisd(0.5, Eigen::Vector3d(1, 2, 3).normalized())
          .toRotationMatrix();
  Rig estimated = Transformed(truth, 1.7, Q, Eigen::Vector3d(3, -1, 2));
  RigMetrics m = EvaluateRig(estimated, truth);
  EXPECT_NEAR(m.scale, 1 / 1.7, 1e-12);
  // The alignment undoes the similarity: a point of the estimated frame
  // goes back where it was.
  const Eigen::Vector3d x(0.3, 1.2, -0.4);
  EXPECT_LT(((m.true_from_estimated *
              (1.7 * Q * x + Eigen::Vector3d(3, -1, 2)).homogeneous())
                 .head<3>() -
             x)
                .norm(),
            1e-9);
  EXPECT_LT(m.max_rotation_deg, 1e-9);
  EXPECT_LT(m.max_center_mm, 1e-9);

  // Camera 3 turned by 0.2 degrees about its centre (the centres, and so
  // the alignment, stay as they were).
  Camera& c = estimated.cameras[3];
  const Eigen::Vector3d center = c.Center();
  c.R = Eigen::AngleAxisd(0.2 * M_PI / 180, Eigen::Vector3d::UnitX()) * c.R;
  c.t = -c.R * center;
  m = EvaluateRig(estimated, truth);
  ASSERT_EQ(m.cameras.size(), 8u);
  EXPECT_EQ(m.cameras[3].name, "cam03");
  EXPECT_NEAR(m.cameras[3].rotation_deg, 0.2, 1e-9);
  EXPECT_NEAR(m.mean_rotation_deg, 0.2 / 8, 1e-9);
  EXPECT_NEAR(m.max_rotation_deg, 0.2, 1e-9);
  EXPECT_LT(m.max_center_mm, 1e-9);
  EXPECT_EQ(m.max_focal_percent, 0);

  // Camera 5's focal length 1 % long and its principal point moved by 3, 4
  // px: intrinsics do not enter the alignment.
  estimated.cameras[5].K(0, 0) *= 1.01;
  estimated.cameras[5].K(1, 1) *= 1.01;
  estimated.cameras[5].K(0, 2) += 3;
  estimated.cameras[5].K(1, 2) += 4;
  m = EvaluateRig(estimated, truth);
  EXPECT_NEAR(m.cameras[5].focal_percent, 1, 1e-9);
  EXPECT_NEAR(m.cameras[5].principal_px, 5, 1e-9);
  EXPECT_NEAR(m.mean_focal_percent, 1.0 / 8, 1e-9);
  EXPECT_NEAR(m.mean_principal_px, 5.0 / 8, 1e-9);
  EXPECT_NEAR(m.max_principal_px, 5, 1e-9);
  EXPECT_NEAR(m.cameras[3].rotation_deg, 0.2, 1e-9);
  EXPECT_EQ(m.cameras[4].focal_percent, 0);
}

TEST(RigMetrics, ACameraWithoutEstimateIsAnError) {
  const Rig truth = Ring();
  Rig estimated = truth;
  estimated.cameras.pop_back();
  try {
    EvaluateRig(estimated, truth);
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("cam07"), std::string::npos);
  }
}

}  // namespace
}  // namespace diffustereo
