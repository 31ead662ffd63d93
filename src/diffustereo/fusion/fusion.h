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
  int erode_px = 2;                // depth borders removed (unreliable)
  double min_confidence = 0.2;     // drop less confident pixels
  double max_depth_jump_m = 0.02;  // neighbours further apart: no normal
  void Check() const;
};

// Points of one view. `image` (BGR8) and `confidence` may be empty.
OrientedPoints DepthToPoints(const Camera& camera, const cv::Mat& depth_m,
                             const cv::Mat& confidence, const cv::Mat& image,
                             const DepthPointsOptions& options);

struct FuseOptions {
  DepthPointsOptions points;
  // Coarse-mesh samples further than this from every view point fill the
  // surfaces no camera sees.
  double completion_radius_m = 0.01;
  int coarse_samples = 400000;
  int poisson_depth = 10;  // octree depth (2^10 cells over the bbox)
  double poisson_scale = 1.1;
  void Check() const;
};

// Views' depth maps (+ confidence, images) and the coarse mesh -> mesh.
TriangleMesh FuseViews(
    const std::vector<Camera>& cameras, const std::vector<cv::Mat>& depths,
    const std::vector<cv::Mat>& confidences, const std::vector<cv::Mat>& images,
    const TriangleMesh& coarse, const FuseOptions& options,
    const std::function<void(const std::string&)>& progress = {});

// Screened Poisson (Open3D) of oriented points; colours are interpolated.
TriangleMesh PoissonSurface(const OrientedPoints& points, int depth,
                            double scale);

}  // namespace diffustereo
