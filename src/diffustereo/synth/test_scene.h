// Textured test scenes for the matching and calibration tests (linked into
// tests only, as ds_synth_testing): a ring of cameras around a mesh, its
// images, masks and exact depth.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <opencv2/core.hpp>
#include <vector>

#include "diffustereo/geometry/camera.h"
#include "diffustereo/geometry/mesh.h"
#include "diffustereo/geometry/rig.h"

namespace diffustereo {

// `cameras` cameras of `size` x `size` px on a ring of radius 2 m at the
// ring target's height, 22 degrees field of view, looking at the axis.
Rig TestRing(int cameras, int size);

struct TestSceneOptions {
  bool textured = true;           // solid-noise albedo; false: one plain colour
  double texture_scale_m = 0.04;  // the noise's finest wavelength, roughly
  // The one light (weight 0.6, ambient 0.4), towards it from the surface.
  Eigen::Vector3d light = Eigen::Vector3d(0.3, 1, 0.6).normalized();
  int supersample = 2;     // s x s samples per pixel
  double noise_sigma = 0;  // sensor noise (8-bit levels)
  uint32_t noise_seed = 1;
};

struct TestScene {
  Rig rig;
  TriangleMesh mesh;
  std::vector<cv::Mat> images;   // CV_8UC3, lit from above and the front
  std::vector<cv::Mat> masks;    // CV_8U, 255 on the mesh
  std::vector<cv::Mat> depth_m;  // CV_32F, 0 off the mesh
};

TestScene RenderTestScene(const Rig& rig, const TriangleMesh& mesh,
                          const TestSceneOptions& options = {});

}  // namespace diffustereo
