#include "diffustereo/geometry/camera.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

#include "diffustereo/util/error.h"

namespace diffustereo {

void Camera::Check() const {
  if (width <= 0 || height <= 0)
    Fail("camera '{}': image size {}x{} must be positive", name, width, height);
  if (!K.allFinite() || !R.allFinite() || !t.allFinite() || !dist.allFinite())
    Fail("camera '{}': K, R, t and dist must be finite (found NaN or Inf)",
         name);
  if (K(0, 0) <= 0 || K(1, 1) <= 0)
    Fail("camera '{}': focal length must be positive (fx={}, fy={})", name,
         K(0, 0), K(1, 1));
  if (K(1, 0) != 0 || K(2, 0) != 0 || K(2, 1) != 0 || K(2, 2) != 1)
    Fail("camera '{}': K must be upper triangular with K[2][2] = 1", name);
  const double orthogonality =
      (R.transpose() * R - Eigen::Matrix3d::Identity()).norm();
  if (orthogonality > 1e-4 || R.determinant() < 0)
    Fail(
        "camera '{}': R is not a rotation (|R^T R - I| = {:.3g}, det = {:.6f})",
        name, orthogonality, R.determinant());
}

bool Camera::HasDistortion() const { return dist.cwiseAbs().maxCoeff() > 0; }

Camera Camera::Undistorted() const {
  Camera out = *this;
  out.dist.setZero();
  return out;
}

Eigen::Vector3d Camera::CamFromWorld(const Eigen::Vector3d& p) const {
  return R * p + t;
}

Eigen::Vector3d Camera::WorldFromCam(const Eigen::Vector3d& p) const {
  return R.transpose() * (p - t);
}

Eigen::Vector3d Camera::Center() const { return -R.transpose() * t; }

Eigen::Vector3d Camera::ViewDirection() const {
  return R.row(2).transpose().normalized();
}

Eigen::Vector3d Camera::UpDirection() const {
  return -R.row(1).transpose().normalized();
}

Eigen::Vector2d Camera::Distort(const Eigen::Vector2d& u) const {
  if (!HasDistortion()) return u;
  const double k1 = dist[0], k2 = dist[1], p1 = dist[2], p2 = dist[3],
               k3 = dist[4];
  const double x = u.x(), y = u.y();
  const double r2 = x * x + y * y;
  const double radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3));
  return {x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
          y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y};
}

Eigen::Vector2d Camera::Undistort(const Eigen::Vector2d& d) const {
  if (!HasDistortion()) return d;
  const double k1 = dist[0], k2 = dist[1], p1 = dist[2], p2 = dist[3],
               k3 = dist[4];
  Eigen::Vector2d u = d;
  for (int iter = 0; iter < 50; ++iter) {
    const double x = u.x(), y = u.y();
    const double r2 = x * x + y * y;
    const double radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3));
    const double dradial = k1 + r2 * (2 * k2 + 3 * k3 * r2);  // d/d(r2)
    const Eigen::Vector2d f(
        x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x) - d.x(),
        y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y - d.y());
    Eigen::Matrix2d J;
    J(0, 0) = radial + 2 * x * x * dradial + 2 * p1 * y + 6 * p2 * x;
    J(0, 1) = 2 * x * y * dradial + 2 * p1 * x + 2 * p2 * y;
    J(1, 0) = 2 * x * y * dradial + 2 * p1 * x + 2 * p2 * y;
    J(1, 1) = radial + 2 * y * y * dradial + 6 * p1 * y + 2 * p2 * x;
    const Eigen::Vector2d step = J.partialPivLu().solve(f);
    u -= step;
    if (step.squaredNorm() < 1e-32) break;
  }
  return u;
}

Eigen::Vector2d Camera::PixelFromNormalized(const Eigen::Vector2d& n) const {
  const Eigen::Vector2d d = Distort(n);
  return {K(0, 0) * d.x() + K(0, 1) * d.y() + K(0, 2),
          K(1, 1) * d.y() + K(1, 2)};
}

Eigen::Vector2d Camera::NormalizedFromPixel(const Eigen::Vector2d& px) const {
  const double y = (px.y() - K(1, 2)) / K(1, 1);
  const double x = (px.x() - K(0, 2) - K(0, 1) * y) / K(0, 0);
  return Undistort({x, y});
}

Eigen::Vector2d Camera::Project(const Eigen::Vector3d& p) const {
  const Eigen::Vector3d c = CamFromWorld(p);
  return PixelFromNormalized(c.head<2>() / c.z());
}

bool Camera::ProjectIfInFront(const Eigen::Vector3d& p,
                              Eigen::Vector2d* pixel) const {
  const Eigen::Vector3d c = CamFromWorld(p);
  if (!(c.z() > 0)) return false;
  *pixel = PixelFromNormalized(c.head<2>() / c.z());
  return true;
}

Eigen::Vector3d Camera::Unproject(const Eigen::Vector2d& pixel,
                                  double depth_m) const {
  const Eigen::Vector2d n = NormalizedFromPixel(pixel);
  return WorldFromCam(Eigen::Vector3d(n.x(), n.y(), 1.0) * depth_m);
}

Eigen::Vector3d Camera::PixelRay(const Eigen::Vector2d& pixel) const {
  const Eigen::Vector2d n = NormalizedFromPixel(pixel);
  return (R.transpose() * Eigen::Vector3d(n.x(), n.y(), 1.0)).normalized();
}

Camera ScaledCamera(const Camera& camera, double scale) {
  return ResizedCamera(
      camera, std::max(1, static_cast<int>(std::lround(camera.width * scale))),
      std::max(1, static_cast<int>(std::lround(camera.height * scale))));
}

double ScaleToFit(const Camera& camera, double longest_px) {
  if (longest_px <= 0) return 1;
  return std::min(1.0, longest_px / std::max(camera.width, camera.height));
}

Camera ResizedCamera(const Camera& camera, int width, int height) {
  Camera c = camera;
  c.width = width;
  c.height = height;
  const double sx = static_cast<double>(c.width) / camera.width;
  const double sy = static_cast<double>(c.height) / camera.height;
  // Pixel centres at integers: u' + 0.5 = s (u + 0.5).
  c.K.row(0) *= sx;
  c.K.row(1) *= sy;
  c.K(0, 2) = sx * (camera.K(0, 2) + 0.5) - 0.5;
  c.K(1, 2) = sy * (camera.K(1, 2) + 0.5) - 0.5;
  return c;
}

}  // namespace diffustereo
