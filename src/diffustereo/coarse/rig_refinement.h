// Refines a ring rig's poses from the images: SIFT matches between ring
// neighbours (and second neighbours) inside the masks, kept where they lie
// near the given epipolar geometry, or dense correspondences from matched
// depth aligned by Lucas-Kanade, then a bundle adjustment of every
// camera's pose (rotation and centre; focal length and principal point too
// if asked) with a prior that holds each camera near its calibration.
// Calibration a few tenths of a degree off moves images by pixels across the
// epipolar lines, which the matcher's ZNCC and consistency checks do not
// survive.
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "diffustereo/geometry/rig.h"

namespace diffustereo {

struct RigRefinementOptions {
  int max_features = 3000;     // SIFT keypoints per image
  double ratio = 0.8;          // Lowe's ratio test
  double max_epipolar_px = 8;  // distance to the given epipolar line
  int neighbours = 2;          // ring neighbours matched on each side
  double huber_px = 1.5;       // robust loss on reprojection errors
  // Prior: one pixel of reprojection error weighs as much as this rotation
  // (degrees) or centre shift (metres) of a camera.
  double prior_rotation_deg = 0.05;
  double prior_center_m = 0.002;
  // Also each camera's focal length and principal point (--refine-
  // intrinsics), with the same kind of prior: a relative focal change of
  // prior_focal, or a principal point shift of prior_principal_px. A
  // shifted principal point and a small turn move a person in the middle
  // of the image alike, so a loose prior lets the two drift together over
  // the rounds (focal noise of 1 %: 0.7 px with 5 px, 0.1 px with 0.5 px).
  bool refine_intrinsics = false;
  double prior_focal = 0.05;
  double prior_principal_px = 0.5;
  int min_matches = 30;  // per pair; fewer: the pair is skipped
  // SIFT matches: below this reprojection RMS (px) with the given rig, it
  // is kept as is.
  double keep_below_px = 0.4;
  // Dense tracks: the given rig is kept where the median distance of the
  // aligned pixels to their epipolar lines under it is below this (px; on
  // people at 1024^2 exact cameras give 0.09-0.17, cameras 0.1 deg off
  // 0.83-0.91). Unlike the reprojection RMS it leaves out the matched
  // depth's error along the lines, and outliers. 0: always refine.
  double dense_keep_below_px = 0.4;
  int num_threads = 0;
  // Dense correspondences (RefineRigFromDepths): samples every step_px on
  // the matched depth, carried into the neighbours by that depth and aligned
  // there (patch_alignment.h: a normalised correlation of a patch_px square
  // under an affine warp, started from the one the depth predicts), kept at
  // correlation >= min_correlation within max_shift_px of the prediction
  // and unless the neighbour matched another surface there (its depth off
  // by more than visibility_m).
  int dense_step_px = 6;
  // Each patch pixel carried by the depth (smoothed over relief_smoothing_px
  // depth pixels) and the patch aligned by a translation, instead of the
  // affine warp: the depth's relief within the patch (a body's curvature)
  // biases the affine fit's centre. Not with refine_intrinsics (a wrong
  // focal length scales the predictions, which a translation cannot
  // follow).
  bool relief_warp = true;
  double relief_smoothing_px = 1.5;
  // The keep test (dense_keep_below_px) runs first on samples this many
  // times sparser (about 1/16 of the alignments at 4): a good rig costs
  // little; 1 tests on the full tracks.
  int dense_check_sparser = 4;
  int dense_neighbours = 2;
  int patch_px = 15;
  double min_correlation = 0.9;
  double max_shift_px = 6;
  double visibility_m = 0.03;
  void Check() const;
};

struct RigRefinementReport {
  int pairs = 0, observations = 0, inliers = 0;
  // Reprojection RMS of all observations with the given rig, and of the
  // inliers (within 3 Huber widths after a first solve) with the result.
  double rms_before_px = 0, rms_after_px = 0;
  // Dense tracks: the median distance to the epipolar lines of the given rig.
  double epipolar_median_px = 0;
  double max_rotation_deg = 0, max_center_m = 0;  // largest change
  double max_focal_change = 0;  // relative, with refine_intrinsics
  bool refined = false;         // false: the given rig was kept
  // Dense refinement: seconds aligning the tracks (the keep test's too) and
  // in the bundle adjustment.
  double tracks_s = 0, adjust_s = 0;
  // Per camera, in rig order: its observations, and the RMS of its
  // observations (of its inliers once refined).
  std::vector<int> camera_observations;
  std::vector<double> camera_rms_px;
  // Cameras that the correspondences hardly reach (fewer than a quarter of
  // the median camera's observations) or fit far worse than the others
  // (RMS above 3 x the median camera's and 1.5 px): a calibration off by
  // more than the refinement corrects.
  std::vector<std::string> suspect_cameras;
};

// How far a refined camera moved from the given one.
struct CameraChange {
  double rotation_deg = 0, center_m = 0;
  double focal = 0;  // relative: f_refined / f_given - 1
};
// Per camera of `refined` (in the order of `given`, same cameras).
std::vector<CameraChange> CameraChanges(const Rig& given, const Rig& refined);
// The report's largest changes (max_rotation_deg, max_center_m,
// max_focal_change) from given to refined.
void SetLargestChanges(const Rig& given, const Rig& refined,
                       RigRefinementReport* report);

// `rig` in ring order with its undistorted images (BGR8) and masks (CV_8U,
// 255 = person). Returns the refined rig (the given one if there was too
// little to match, or it was already consistent). The prior holds each
// camera near `calibration` (the same cameras; `rig` when null), so that
// rounds that start from a refined rig do not drift along what the images
// cannot tell apart.
Rig RefineRig(const Rig& rig, const std::vector<cv::Mat>& images,
              const std::vector<cv::Mat>& masks,
              const RigRefinementOptions& options,
              RigRefinementReport* report = nullptr,
              const Rig* calibration = nullptr);

// The same bundle adjustment on dense correspondences instead of SIFT:
// `depth_m` (one per camera, CV_32F, 0 = none, any size with the camera's
// aspect) are matched depths under `rig`, e.g. the coarse stage's matches
// before their consistency check. A fraction of a degree of calibration
// error moves the images by pixels, which the alignment recovers to a small
// fraction of a pixel wherever the surface is textured.
Rig RefineRigFromDepths(const Rig& rig, const std::vector<cv::Mat>& images,
                        const std::vector<cv::Mat>& masks,
                        const std::vector<cv::Mat>& depth_m,
                        const RigRefinementOptions& options,
                        RigRefinementReport* report = nullptr,
                        const Rig* calibration = nullptr);

}  // namespace diffustereo
