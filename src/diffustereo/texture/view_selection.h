// Per-face view selection for texturing (Waechter et al., ECCV 2014): a data
// term per (face, view) that prefers large, frontal, unoccluded projections
// inside the view's mask, and a Potts smoothness over face adjacency,
// minimised by min-sum loopy belief propagation followed by ICM sweeps.
#pragma once

#include <opencv2/core.hpp>
#include <vector>

#include "diffustereo/geometry/camera.h"
#include "diffustereo/geometry/mesh.h"

namespace diffustereo {

// One photo that may paint the mesh: undistorted camera, its image and mask.
struct TextureView {
  Camera camera;  // without distortion (Capture::UndistortedRig)
  cv::Mat image;  // H x W, BGR8
  cv::Mat mask;   // H x W, CV_8U, 255 = may paint; empty = everywhere
};

struct ViewSelectionOptions {
  // A view sees a face only when the angle between the face normal and the
  // direction to the camera has a cosine above this (84 degrees).
  double min_cos = 0.1;
  // Depth test against the mesh's own render: a sample point is unoccluded
  // when its depth is within this of the rendered depth, plus one pixel
  // footprint times the slope of the face.
  double depth_tolerance_m = 0.01;
  // A view sees a face strictly when its centroid and three inner points
  // pass the depth test inside the mask eroded by this many pixels (mixed
  // silhouette pixels); else, relaxed, when the centroid passes it inside
  // the mask as given: its quality is then scaled by `relaxed_weight`, so
  // that it only paints faces no view sees strictly (thin limbs at low
  // resolution, a mesh larger than the silhouettes).
  int mask_erode_px = 2;
  double relaxed_weight = 1e-3;
  // Potts weight per shared edge, against data costs in [0, 1].
  double smoothness = 0.5;
  int bp_iterations = 10;
  int icm_sweeps = 3;
  int num_threads = 0;
  void Check() const;
};

// Faces adjacent through a shared edge, as CSR: the neighbours of face f are
// neighbors[start[f] .. start[f + 1]).
struct FaceAdjacency {
  std::vector<int> start;      // #F + 1
  std::vector<int> neighbors;  // face ids
  int Degree(int f) const { return start[f + 1] - start[f]; }
};
FaceAdjacency ComputeFaceAdjacency(const TriangleMesh& mesh);

// #F x #V, row-major: the quality of view v for face f (projected area in
// px^2 times the cosine of the viewing angle; times relaxed_weight when
// only the relaxed test passes), 0 where v cannot paint f (back-facing,
// occluded, outside the image or the mask).
std::vector<float> ComputeFaceViewQuality(const std::vector<TextureView>& views,
                                          const TriangleMesh& mesh,
                                          const ViewSelectionOptions& options);

// The view of each face (-1: no view sees it), minimising
//   sum_f D_f(l_f) + smoothness * #{adjacent faces with different views},
// D_f(v) = 1 - q(f, v) / max_v q(f, v) over the views that see f.
std::vector<int> SelectViews(const std::vector<float>& quality, int num_views,
                             const FaceAdjacency& adjacency,
                             const ViewSelectionOptions& options);

// The energy above (for tests and logging); faces labelled -1 add nothing.
double LabelingEnergy(const std::vector<float>& quality, int num_views,
                      const FaceAdjacency& adjacency,
                      const std::vector<int>& labels, double smoothness);

}  // namespace diffustereo
