// Visual hull from silhouettes: a signed silhouette distance carved on a
// voxel grid, its zero level set by surface nets, then light smoothing.
#pragma once

#include <opencv2/core.hpp>
#include <vector>

#include "diffustereo/geometry/mesh.h"
#include "diffustereo/geometry/rig.h"

namespace diffustereo {

struct VisualHullOptions {
  // Grid spacing: voxel_m, or a share of the cameras' median pixel
  // footprint at the subject when that is coarser (a 128-pixel capture's
  // hull is no more accurate at 4 mm than at half its 19 mm pixels, and 20x
  // slower; from about 400 pixels on, 4 mm is the finer).
  double voxel_m = 0.004;
  double voxel_footprints = 0.5;
  // Masks are trusted to within this many pixels: the hull grows by it, so
  // a slightly eroded mask does not cut into the body.
  double tolerance_px = 1.0;
  // How many views may disagree (say "outside") at a point that is still
  // kept: 1 survives one bad mask, at the price of a fatter hull.
  int allowed_disagreeing_views = 0;
  int smoothing_iterations = 4;  // Taubin passes after meshing
  int num_threads = 0;
  void Check() const;
};

// The grid spacing VisualHull uses on `rig` (see voxel_footprints).
double HullVoxel(const Rig& rig, const VisualHullOptions& options);

struct VisualHullStats {
  int nx = 0, ny = 0, nz = 0;  // fine grid
  double voxel_m = 0;
  double seconds = 0;
};

// `rig` must be undistorted, `masks` (CV_8U, 255 = person) one per camera at
// the camera's size. Throws Error naming the camera if a mask is empty, and
// if the silhouettes have no common volume.
TriangleMesh VisualHull(const Rig& rig, const std::vector<cv::Mat>& masks,
                        const VisualHullOptions& options = {},
                        VisualHullStats* stats = nullptr);

}  // namespace diffustereo
