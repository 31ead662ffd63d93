// Simple shapes and cameras for tests, fixtures and rig presets.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "diffustereo/geometry/camera.h"
#include "diffustereo/geometry/mesh.h"
#include "diffustereo/geometry/rig.h"

namespace diffustereo {

// Icosahedron subdivided `subdivisions` times, projected onto the sphere:
// 20 * 4^s faces, outward-facing.
TriangleMesh MakeIcosphere(int subdivisions, double radius_m,
                           const Eigen::Vector3d& center_in_world);

// Rectangle centred at `center`, spanned by unit `axis_u` and `axis_v`
// (half-sizes in metres), as two triangles with normal axis_u x axis_v.
TriangleMesh MakeRectangle(const Eigen::Vector3d& center,
                           const Eigen::Vector3d& axis_u,
                           const Eigen::Vector3d& axis_v, double half_u_m,
                           double half_v_m);

// Camera at `center` looking at `target`, image-up close to `up`, principal
// point at the image centre ((w-1)/2, (h-1)/2).
Camera LookAtCamera(const std::string& name, int width, int height,
                    double focal_px, const Eigen::Vector3d& center,
                    const Eigen::Vector3d& target,
                    const Eigen::Vector3d& up = Eigen::Vector3d::UnitY());

struct RingRigOptions {
  int num_cameras = 8;
  double radius_m = 2.5;               // ring radius around the target
  double height_m = 1.3;               // camera height above the floor (y = 0)
  Eigen::Vector3d target{0, 0.95, 0};  // point every camera looks at
  int width = 1024;
  int height = 1024;
  double fov_deg = 45;           // vertical field of view
  double start_azimuth_deg = 0;  // azimuth of camera 0 (around +y, from +z)
  // Extra cameras at these azimuths relative to camera 0 (the 20/30/45 degree
  // pairs of the evaluation), named "extra<deg>".
  std::vector<double> extra_azimuths_deg;
  void Check() const;
};

// Cameras evenly on a horizontal ring (y up), named cam00, cam01, ...
Rig MakeRingRig(const RingRigOptions& options);

}  // namespace diffustereo
