// Pinhole camera with optional OpenCV distortion (k1 k2 p1 p2 k3).
//
// Conventions (docs/formats.md): world->camera is x_cam = R * x_world + t
// (OpenCV), camera looks along +z, x right, y down. Pixel centres sit at
// integer coordinates: pixel (0, 0) covers [-0.5, 0.5]^2. Depth is camera-z in
// metres.
#pragma once

#include <Eigen/Core>
#include <string>

namespace diffustereo {

struct Camera {
  std::string name;
  int width = 0;   // pixels
  int height = 0;  // pixels
  // Intrinsics: [fx s cx; 0 fy cy; 0 0 1], pixels.
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  // cam_from_world rotation and translation (metres).
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  // OpenCV distortion k1 k2 p1 p2 k3 of normalized coordinates; all zero =
  // plain pinhole.
  Eigen::Matrix<double, 5, 1> dist = Eigen::Matrix<double, 5, 1>::Zero();

  // Throws Error naming the camera if the size or focal is not positive,
  // R is not a rotation (|R^T R - I| > 1e-4 or det < 0), or a value is not
  // finite.
  void Check() const;

  bool HasDistortion() const;
  // The same camera with the distortion removed (for undistorted images).
  Camera Undistorted() const;

  Eigen::Vector3d CamFromWorld(const Eigen::Vector3d& point_in_world) const;
  Eigen::Vector3d WorldFromCam(const Eigen::Vector3d& point_in_cam) const;
  // Optical centre in world coordinates.
  Eigen::Vector3d Center() const;
  // Unit optical axis (+z of the camera) in world coordinates.
  Eigen::Vector3d ViewDirection() const;
  // Unit "up" of the image (-y of the camera) in world coordinates.
  Eigen::Vector3d UpDirection() const;

  // Pixel of a world point (distortion applied). The point must be in front
  // of the camera (z > 0); ProjectIfInFront tells.
  Eigen::Vector2d Project(const Eigen::Vector3d& point_in_world) const;
  bool ProjectIfInFront(const Eigen::Vector3d& point_in_world,
                        Eigen::Vector2d* pixel) const;
  // World point at camera-z `depth_m` on the ray of `pixel`.
  Eigen::Vector3d Unproject(const Eigen::Vector2d& pixel, double depth_m) const;
  // Unit direction (world) of the ray through `pixel`; origin is Center().
  Eigen::Vector3d PixelRay(const Eigen::Vector2d& pixel) const;

  // Normalized image coordinates (x/z, y/z) <-> pixels, distortion included.
  Eigen::Vector2d PixelFromNormalized(const Eigen::Vector2d& normalized) const;
  Eigen::Vector2d NormalizedFromPixel(const Eigen::Vector2d& pixel) const;
  // Distortion of normalized coordinates and its inverse (Newton, converges
  // to ~1e-15 inside the image for realistic lens coefficients).
  Eigen::Vector2d Distort(const Eigen::Vector2d& undistorted) const;
  Eigen::Vector2d Undistort(const Eigen::Vector2d& distorted) const;

  double FocalX() const { return K(0, 0); }
  double FocalY() const { return K(1, 1); }
  Eigen::Vector2d PrincipalPoint() const { return {K(0, 2), K(1, 2)}; }
};

// A camera for an image resized by `scale` (pixel centres stay at integers).
Camera ScaledCamera(const Camera& camera, double scale);
// The scale (<= 1) that brings the camera's longest side to at most
// `longest_px`; 1 for longest_px <= 0.
double ScaleToFit(const Camera& camera, double longest_px);
// The same for an image resized to width x height (e.g. back to the size
// a scaled camera came from).
Camera ResizedCamera(const Camera& camera, int width, int height);

}  // namespace diffustereo
