// Multi-view fusion (paper Sec. 3.3): refined depth maps -> oriented points
// (borders eroded, low confidence dropped) -> completion with the coarse
// mesh where no view sees -> screened Poisson -> a watertight mesh with
// vertex colours.
#pragma once

#include <filesystem>
#include <functional>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "diffustereo/fusion/components.h"
#include "diffustereo/fusion/nonrigid_icp.h"
#include "diffustereo/geometry/camera.h"
#include "diffustereo/geometry/mesh.h"

namespace diffustereo {

struct OrientedPoints {
  MatrixX3dR points;   // #P x 3, metres
  MatrixX3dR normals;  // #P x 3, unit, towards the camera that saw them
  MatrixX3dR colors;   // #P x 3, RGB in [0, 1] (may be empty)
  std::vector<float> confidence;  // #P
  int Size() const { return static_cast<int>(points.rows()); }
  void Append(const OrientedPoints& other);
};

struct DepthPointsOptions {
  int erode_px = 2;             // depth borders removed (unreliable)
  double min_confidence = 0.2;  // drop less confident pixels
  // Neighbours further apart than this many pixel footprints (z / f) are
  // across a depth edge: no normal from them.
  double max_depth_jump_px = 8;
  void Check() const;
};

// Points of one view. `image` (BGR8) and `confidence` may be empty.
// `pixels` (optional) receives each point's pixel.
OrientedPoints DepthToPoints(const Camera& camera, const cv::Mat& depth_m,
                             const cv::Mat& confidence, const cv::Mat& image,
                             const DepthPointsOptions& options,
                             std::vector<cv::Point>* pixels = nullptr);

struct FuseOptions {
  DepthPointsOptions points;
  bool icp = true;  // non-rigid ICP between the views before meshing
  NonRigidIcpOptions icp_options;
  // Coarse-mesh samples further than this from every view point fill the
  // surfaces no camera sees.
  // (Radius and margin are at least 3 pixel footprints at the subject, so
  // that low-resolution views are not filled in between their points.)
  double completion_radius_m = 0.01;
  // ... and that no view sees past by more than this margin.
  double free_space_margin_m = 0.01;
  // Points are averaged on a voxel grid of this size before Poisson (speed;
  // about a pixel's footprint). 0: no downsampling.
  double voxel_m = 0.002;
  int coarse_samples = 400000;
  // Octree depth (2^depth cells across the bounding box); 0 = from the
  // image size: 9 at 1024 px (4 mm cells for a person; 10 measured no more
  // accurate on exact depths and took 4x longer), +1 per doubling.
  int poisson_depth = 0;
  double poisson_scale = 1.1;
  // Poisson vertices further than this from every input point (surface
  // the octree invented, e.g. between legs) are removed with their faces
  // when they form components of their own; 0 disables.
  double trim_distance_m = 0.02;
  // Components no camera can see (voids, shells inside the largest) and
  // small ones further than the stray distance from it are removed
  // (components.h): a person is one surface.
  bool remove_hidden_components = true;
  double stray_share = 0.05;
  double stray_distance_m = 0.02;
  void Check() const;
};

struct FuseReport {
  int view_points = 0;
  int completion_points = 0;
  NonRigidIcpReport icp;
  HiddenComponentStats hidden;
  double points_s = 0, icp_s = 0, poisson_s = 0;
};

// Views' depth maps (+ confidence, images) and the coarse mesh -> mesh.
// Pixels below the minimum confidence (e.g. 0: not refined) become no
// points; the coarse mesh fills them. With no point at all, the result is the
// coarse mesh itself, coloured.
// `free_space_depths` (optional, one per camera, may be empty mats): depth
// maps that only carve, in the completion's free-space test, instead of
// `depths` (e.g. matches too uncertain to become points).
TriangleMesh FuseViews(
    const std::vector<Camera>& cameras, const std::vector<cv::Mat>& depths,
    const std::vector<cv::Mat>& confidences, const std::vector<cv::Mat>& images,
    const TriangleMesh& coarse, const FuseOptions& options,
    const std::function<void(const std::string&)>& progress = {},
    FuseReport* report = nullptr,
    const std::vector<cv::Mat>* free_space_depths = nullptr);

// Vertex colours (RGB in [0, 1]) of `mesh` from the views that see each
// vertex: in front of the camera, facing it, its camera depth within
// `tolerance_m` of the view's depth map (H x W CV_32F, 0 = none); weighted
// by the cosine to the camera. Vertices no view sees get the mean colour.
void ColorFromViews(TriangleMesh& mesh, const std::vector<Camera>& cameras,
                    const std::vector<cv::Mat>& depths,
                    const std::vector<cv::Mat>& images,
                    double tolerance_m = 0.01);

struct Capture;

// The inputs of FuseViews for every view of `capture`: depth maps from
// DIR/depth/<view>.tiff (confidence from DIR/confidence/ if there), or the
// capture's ground-truth depth when `dir` is empty; images undistorted. A
// view without a depth map gets empty mats and a warning; throws Error
// naming `dir` if no view has one.
struct ViewInputs {
  std::vector<cv::Mat> depths, confidences, images;
  int missing = 0;
};
ViewInputs LoadViewInputs(const Capture& capture,
                          const std::filesystem::path& dir);

// Screened Poisson (Open3D) of oriented points, averaged first on a voxel
// grid of `voxel_m` (0: none); colours are interpolated.
TriangleMesh PoissonSurface(const OrientedPoints& points, int depth,
                            double scale, double voxel_m = 0);

// Removes the connected components of `mesh` that have no vertex within
// `distance_m` of any of the #P x 3 `points`: closed surfaces that Poisson
// invented away from the data. Components are removed whole, so a
// watertight mesh stays watertight.
TriangleMesh TrimInventedComponents(const TriangleMesh& mesh,
                                    const MatrixX3dR& points,
                                    double distance_m);

}  // namespace diffustereo
