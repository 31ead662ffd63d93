#include "diffustereo/geometry/primitives.h"

#include <Eigen/Geometry>
#include <cmath>
#include <map>
#include <utility>
#include <vector>

#include "diffustereo/util/error.h"

namespace diffustereo {

TriangleMesh MakeIcosphere(int subdivisions, double radius_m,
                           const Eigen::Vector3d& center) {
  DS_CHECK(subdivisions >= 0 && subdivisions <= 10);
  const double p = (1.0 + std::sqrt(5.0)) / 2.0;
  std::vector<Eigen::Vector3d> v = {{-1, p, 0},  {1, p, 0},   {-1, -p, 0},
                                    {1, -p, 0},  {0, -1, p},  {0, 1, p},
                                    {0, -1, -p}, {0, 1, -p},  {p, 0, -1},
                                    {p, 0, 1},   {-p, 0, -1}, {-p, 0, 1}};
  for (auto& x : v) x.normalize();
  std::vector<Eigen::Vector3i> f = {
      {0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
      {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
      {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
      {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
  for (int s = 0; s < subdivisions; ++s) {
    std::map<std::pair<int, int>, int> midpoint;
    auto mid = [&](int a, int b) {
      const auto key = std::minmax(a, b);
      auto it = midpoint.find(key);
      if (it != midpoint.end()) return it->second;
      v.push_back((v[a] + v[b]).normalized());
      const int id = static_cast<int>(v.size()) - 1;
      midpoint.emplace(key, id);
      return id;
    };
    std::vector<Eigen::Vector3i> next;
    next.reserve(f.size() * 4);
    for (const auto& t : f) {
      const int ab = mid(t[0], t[1]), bc = mid(t[1], t[2]),
                ca = mid(t[2], t[0]);
      next.push_back({t[0], ab, ca});
      next.push_back({t[1], bc, ab});
      next.push_back({t[2], ca, bc});
      next.push_back({ab, bc, ca});
    }
    f.swap(next);
  }
  TriangleMesh mesh;
  mesh.vertices.resize(v.size(), 3);
  for (size_t i = 0; i < v.size(); ++i)
    mesh.vertices.row(i) = (center + radius_m * v[i]).transpose();
  mesh.faces.resize(f.size(), 3);
  for (size_t i = 0; i < f.size(); ++i) mesh.faces.row(i) = f[i].transpose();
  return mesh;
}

TriangleMesh MakeRectangle(const Eigen::Vector3d& center,
                           const Eigen::Vector3d& axis_u,
                           const Eigen::Vector3d& axis_v, double half_u,
                           double half_v) {
  TriangleMesh mesh;
  mesh.vertices.resize(4, 3);
  mesh.vertices.row(0) = (center - half_u * axis_u - half_v * axis_v);
  mesh.vertices.row(1) = (center + half_u * axis_u - half_v * axis_v);
  mesh.vertices.row(2) = (center + half_u * axis_u + half_v * axis_v);
  mesh.vertices.row(3) = (center - half_u * axis_u + half_v * axis_v);
  mesh.faces.resize(2, 3);
  mesh.faces << 0, 1, 2, 0, 2, 3;
  mesh.uvs.resize(4, 2);
  mesh.uvs << 0, 0, 1, 0, 1, 1, 0, 1;
  mesh.face_uvs = mesh.faces;
  return mesh;
}

Camera LookAtCamera(const std::string& name, int width, int height,
                    double focal_px, const Eigen::Vector3d& center,
                    const Eigen::Vector3d& target, const Eigen::Vector3d& up) {
  const Eigen::Vector3d z = (target - center).normalized();
  Eigen::Vector3d x = z.cross(up);  // image right; y = z x x points down
  if (x.norm() < 1e-9) x = z.unitOrthogonal();
  x.normalize();
  const Eigen::Vector3d y = z.cross(x);
  Camera camera;
  camera.name = name;
  camera.width = width;
  camera.height = height;
  camera.K << focal_px, 0, (width - 1) / 2.0, 0, focal_px, (height - 1) / 2.0,
      0, 0, 1;
  camera.R.row(0) = x.transpose();
  camera.R.row(1) = y.transpose();
  camera.R.row(2) = z.transpose();
  camera.t = -camera.R * center;
  return camera;
}

void RingRigOptions::Check() const {
  if (num_cameras < 2)
    Fail("a rig needs at least 2 cameras, got {}", num_cameras);
  if (width <= 0 || height <= 0 || width > 8192 || height > 8192)
    Fail("resolution {}x{} must be within 1..8192", width, height);
  if (!(radius_m > 0)) Fail("ring radius must be positive, got {}", radius_m);
  if (!(fov_deg > 1 && fov_deg < 170))
    Fail("field of view {} degrees must be within (1, 170)", fov_deg);
}

Rig MakeRingRig(const RingRigOptions& options) {
  options.Check();
  const double focal =
      0.5 * options.height / std::tan(0.5 * options.fov_deg * M_PI / 180.0);
  Rig rig;
  auto add = [&](const std::string& name, double azimuth_deg) {
    const double a = azimuth_deg * M_PI / 180.0;
    const Eigen::Vector3d center(
        options.target.x() + options.radius_m * std::sin(a), options.height_m,
        options.target.z() + options.radius_m * std::cos(a));
    rig.cameras.push_back(LookAtCamera(name, options.width, options.height,
                                       focal, center, options.target));
  };
  for (int i = 0; i < options.num_cameras; ++i)
    add(fmt::format("cam{:02d}", i),
        options.start_azimuth_deg + 360.0 * i / options.num_cameras);
  for (double extra : options.extra_azimuths_deg)
    add(fmt::format("extra{:g}", extra), options.start_azimuth_deg + extra);
  return rig;
}

}  // namespace diffustereo
