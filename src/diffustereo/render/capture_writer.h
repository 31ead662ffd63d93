// Renders a mesh from a rig into a capture directory (DESIGN.md §2): colour
// images, masks, ground-truth depth and mesh, cameras.json written last.
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <functional>
#include <opencv2/core.hpp>
#include <vector>

#include "diffustereo/geometry/mesh.h"
#include "diffustereo/geometry/rig.h"
#include "diffustereo/render/ray_caster.h"

namespace diffustereo {

struct ShadingOptions {
  // Directional lights (unit vectors towards the light, world) and their
  // intensities; plus ambient.
  std::vector<Eigen::Vector3d> light_directions = {
      Eigen::Vector3d(0.3, 0.8, 0.5).normalized(),
      Eigen::Vector3d(-0.6, 0.3, -0.4).normalized()};
  std::vector<double> light_intensities = {0.75, 0.35};
  double ambient = 0.25;
  Eigen::Vector3d background_rgb{0.05, 0.05, 0.05};   // in [0, 1]
  Eigen::Vector3d default_albedo_rgb{0.7, 0.7, 0.7};  // without colours
  void Check() const;
};

// 8-bit BGR image of the rendered view: Lambert shading of the mesh albedo
// (vertex colours, else texture via UVs, else default_albedo).
cv::Mat ShadeView(const RenderedView& view, const TriangleMesh& mesh,
                  const ShadingOptions& options);

struct CaptureWriteOptions {
  ShadingOptions shading;
  bool write_gt = true;  // gt/mesh.ply and gt/depth/
  // Called after each view with (views done, total).
  std::function<void(int, int)> progress;
};

// Renders every camera of `rig` and writes the capture into `dir`.
void RenderCapture(const TriangleMesh& mesh, const Rig& rig,
                   const std::filesystem::path& dir,
                   const CaptureWriteOptions& options = {});

}  // namespace diffustereo
