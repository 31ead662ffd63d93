// Embree ray casting: per-camera depth, mask, normals, triangle ids and
// barycentrics; single rays; closest-point (point-to-mesh distance) queries.
// Thread-safe after construction; queries run in parallel.
#pragma once

#include <Eigen/Core>
#include <memory>
#include <opencv2/core.hpp>
#include <vector>

#include "diffustereo/geometry/camera.h"
#include "diffustereo/geometry/mesh.h"

namespace diffustereo {

struct RayHit {
  bool hit = false;
  double distance_m = 0;  // along the unit ray direction
  int geometry_id = -1;   // as returned by AddMesh / AddSphere
  int primitive_id = -1;  // triangle index (meshes) or 0 (spheres)
  double u = 0, v = 0;    // barycentrics: p = (1-u-v) V0 + u V1 + v V2
  Eigen::Vector3d point_in_world = Eigen::Vector3d::Zero();
  // Unit normal at the hit, world frame, turned to face the ray origin.
  Eigen::Vector3d normal_in_world = Eigen::Vector3d::Zero();
};

struct RenderOptions {
  bool normals = true;  // fill RenderedView::normal_in_world
  bool ids = true;      // fill triangle_id and barycentric
  // Interpolate mesh vertex normals when present (shading); otherwise face
  // normals.
  bool smooth_normals = false;
  int num_threads = 0;  // 0 = all cores
  void Check() const;
};

// Maps of one camera view, all H x W (the camera's size).
struct RenderedView {
  cv::Mat depth_m;          // CV_32F, camera-z metres, 0 = no surface
  cv::Mat mask;             // CV_8U, 255 where depth_m > 0
  cv::Mat normal_in_world;  // CV_32FC3 (x, y, z), unit, facing the camera
  cv::Mat triangle_id;      // CV_32S, primitive id, -1 = miss
  cv::Mat barycentric;      // CV_32FC2 (u, v) of the hit triangle
};

class RayCaster {
 public:
  RayCaster();
  // A caster over one mesh, ready for queries.
  explicit RayCaster(const TriangleMesh& mesh);
  ~RayCaster();
  RayCaster(const RayCaster&) = delete;
  RayCaster& operator=(const RayCaster&) = delete;

  // Adds geometry (before Commit). Returns the geometry id. The mesh is
  // copied. Throws Error if the mesh has no faces or bad indices.
  int AddMesh(const TriangleMesh& mesh);
  // An exact (double-precision) sphere: test fixtures with analytic answers.
  int AddSphere(const Eigen::Vector3d& center_in_world, double radius_m);
  // Builds the acceleration structure. Queries before Commit throw.
  void Commit();

  // `smooth_normal`: interpolate the mesh's vertex normals when it has them.
  RayHit Cast(const Eigen::Vector3d& origin_in_world,
              const Eigen::Vector3d& unit_direction_in_world,
              double max_distance_m = 1e30, bool smooth_normal = false) const;

  // Renders the maps of `camera`, with its distortion when it has some.
  RenderedView Render(const Camera& camera,
                      const RenderOptions& options = {}) const;

  struct ClosestPoint {
    double distance_m = 0;
    Eigen::Vector3d point_in_world = Eigen::Vector3d::Zero();
    int geometry_id = -1;
    int primitive_id = -1;
  };
  // Closest surface point to `point`; distance_m = +inf if none within
  // `max_distance_m`.
  ClosestPoint Closest(const Eigen::Vector3d& point_in_world,
                       double max_distance_m = 1e30) const;
  // Unsigned distances of #P x 3 points to the surface (parallel).
  std::vector<double> Distances(const MatrixX3dR& points_in_world,
                                int num_threads = 0) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace diffustereo
