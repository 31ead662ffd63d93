// Non-rigid ICP between views (paper Sec. 3.3): each view's points move
// by a smooth per-view deformation field so that overlapping views, and
// the coarse mesh, agree.
//
// The field is a 3D displacement per node of a regular image grid
// (default every width/16 px), interpolated bilinearly to the pixels.
// Per-point displacements (as in the paper) would be ~2.5 M unknowns for
// 8 views at 1024²; the errors ICP must remove (calibration, stereo bias)
// are low-frequency, and a grid keeps the system at a few thousand
// unknowns, which Eigen's sparse Cholesky solves in well under a second.
#pragma once

#include <opencv2/core.hpp>
#include <vector>

#include "diffustereo/geometry/camera.h"
#include "diffustereo/geometry/mesh.h"

namespace diffustereo {

struct NonRigidIcpOptions {
  int node_spacing_px = 0;   // grid spacing; 0: max(8, width / 16)
  int sample_stride_px = 0;  // data-term samples; 0: max(2, width / 256)
  // Correspondence radius, as a multiple of the pixel footprint at the
  // subject (2 mm at 2048² in the paper = about 1 px): shrinks linearly
  // from `radius_start_px` to `radius_end_px` over the iterations.
  double radius_start_px = 4.0;
  double radius_end_px = 2.0;
  // ... but never more than this: at low resolution a few pixels span
  // centimetres, and arm and torso would pull on each other.
  double max_radius_m = 0.012;
  double min_normal_cos = 0.5;  // corresponding normals within 60°
  double smoothness = 1.0;      // neighbouring nodes, weight (s / d)²
  double coarse_weight = 0.1;   // pull towards the coarse mesh
  // Pull towards zero displacement, per data term. It holds the directions
  // the data barely sees (sliding along the surface), which otherwise
  // wander by centimetres and change the correspondences.
  double damping = 0.1;
  int iterations = 10;
  double tolerance_m = 1e-4;  // stop when no node moves more than this
  void Check() const;
};

struct NonRigidIcpReport {
  int iterations = 0;
  int correspondences = 0;  // view-view pairs in the last iteration
  double rms_before_m = 0;  // point-to-plane, view-view
  double rms_after_m = 0;
  std::vector<double> mean_displacement_m;  // per view
};

// One view's input: its points (from DepthToPoints) and their pixels.
struct IcpView {
  const Camera* camera = nullptr;
  cv::Size size;                                   // image size
  const MatrixX3dR* points = nullptr;              // #P x 3
  const MatrixX3dR* normals = nullptr;             // #P x 3
  const std::vector<cv::Point>* pixels = nullptr;  // #P
};

// Returns per view the #P x 3 displacement of each point (metres).
// `coarse` may be empty (then only views pull on each other).
std::vector<MatrixX3dR> NonRigidIcp(const std::vector<IcpView>& views,
                                    const TriangleMesh& coarse,
                                    const NonRigidIcpOptions& options,
                                    NonRigidIcpReport* report = nullptr);

}  // namespace diffustereo
