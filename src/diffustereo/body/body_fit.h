// Fits the body model to what the cameras saw: global pose, the rotations
// of the joints that shape a standing person, and the macro values, to
// surface points (one-sided: clothing lies outside the body) and masks (the
// body projects inside every silhouette), with pose and shape priors.
// Staged as multi-view fits usually are: the global pose from several yaw
// starts, then the joints, then the shape; correspondences are recomputed
// between the stages' rounds (ICP).
#pragma once

#include <Eigen/Core>
#include <functional>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "diffustereo/body/body_model.h"
#include "diffustereo/body/body_pose.h"
#include "diffustereo/geometry/camera.h"

namespace diffustereo {

struct BodyFitOptions {
  int max_points = 4000;          // data points used (an even subsample)
  int silhouette_samples = 2000;  // body vertices tested against the masks
  double mask_size_px = 512;      // masks are tested at about this size
  int yaw_starts = 8;             // initial headings tried, evenly spaced
  // Points inside the body (it pokes through what was seen) cost
  // quadratically at this scale; points outside (cloth) pull with a weight
  // that saturates beyond about 3 outside_sigma_m.
  double inside_sigma_m = 0.004;
  double outside_sigma_m = 0.01;
  double outside_weight = 0.3;
  double max_distance_m = 0.08;      // correspondences further: outliers
  double silhouette_sigma_px = 1.0;  // at the mask test size
  double silhouette_weight = 1.0;
  // Silhouette coverage: contour samples per mask pull the nearest
  // projected body vertex (robust beyond ~30 sigma).
  int contour_samples = 250;
  double coverage_sigma_px = 2.0;
  double coverage_weight = 0.3;
  // The lowest body vertex sits this far above the person's lowest point
  // (a standing person's sole under the shoe).
  double sole_m = 0.006;
  double floor_weight = 0.2;
  double pose_prior_weight = 1.0;
  double shape_prior_weight = 0.5;
  // Acceptance: the fit is used only when all hold.
  double max_outside_share = 0.03;      // rendered body pixels off the masks
  double max_median_distance_m = 0.02;  // points to the body
  double min_near_share = 0.85;         // points within max_distance_m
  // Body vertices inside another part of the body (winding number above
  // 1.2): a limb through the torso fits the rest of the data as well as the
  // true pose when the points it misses are few.
  double max_self_penetration_share = 0.01;
  int num_threads = 0;
  std::function<void(const std::string&)> progress;
  void Check() const;
};

struct BodyFitInput {
  std::vector<Camera> cameras;  // undistorted
  std::vector<cv::Mat> masks;   // CV_8U at each camera's size, 255 = person
  // Surface points (world, metres) with unit normals towards the camera
  // that saw them: consistently matched depths.
  MatrixX3dR points, normals;
  // Points spanning the person's extent (e.g. the visual hull's vertices)
  // for the initial height and centre; `points` when empty.
  MatrixX3dR extent;
  Eigen::Vector3d up = Eigen::Vector3d::UnitY();  // the rig's vertical
};

struct BodyFit {
  BodyParams params;
  PosedBody body;
  bool used = false;                  // good enough to act as a prior
  std::string reason;                 // why not, when not used
  double outside_share = 0;           // rendered body pixels outside the masks
  double median_distance_m = 0;       // points to the body surface
  double near_share = 0;              // points within max_distance_m
  double inside_rms_m = 0;            // RMS depth of points inside the body
  double self_penetration_share = 0;  // body vertices inside the body
  double start_yaw_deg = 0;           // the heading start that won
  int points = 0, iterations = 0;
  double seconds = 0;
};

// Throws Error when the input is unusable (no cameras, masks of the wrong
// size, no points).
BodyFit FitBody(const BodyModel& model, const BodyFitInput& input,
                const BodyFitOptions& options = {});

// The bones the fit rotates (the rest stay at the rest pose).
const std::vector<std::string>& FittedBones();

}  // namespace diffustereo
