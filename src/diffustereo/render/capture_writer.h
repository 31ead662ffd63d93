// Colour rendering (supersampled Lambert + optional Blinn-Phong) and writing
// a rendered rig as a capture directory (docs/formats.md): images, masks,
// ground-truth depth and mesh, cameras.json last.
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

struct Light {
  Eigen::Vector3d direction_to_light = Eigen::Vector3d::UnitY();  // world
  double intensity = 1.0;
};

struct Lighting {
  std::vector<Light> lights = {
      {Eigen::Vector3d(0.3, 0.8, 0.5).normalized(), 0.75},
      {Eigen::Vector3d(-0.6, 0.3, -0.4).normalized(), 0.35}};
  double ambient = 0.25;
  double specular = 0.0;  // Blinn-Phong weight; 0 = Lambertian only
  double shininess = 20.0;
  void Check() const;
};

// Albedo (linear RGB in [0, 1]) of a hit: geometry id, triangle, barycentrics.
using AlbedoFunction = std::function<Eigen::Vector3d(int geometry, int triangle,
                                                     double u, double v)>;

// Vertex colours, else the texture via UVs, else grey.
AlbedoFunction MeshAlbedo(const TriangleMesh& mesh);

struct ColorRenderOptions {
  int supersample = 2;  // s x s stratified samples per pixel
  Lighting lighting;
  int num_threads = 0;
  void Check() const;
};

// 8-bit BGR (sRGB-encoded) image; `background` (H x W BGR8, may be empty =
// black) shows where rays miss, blended at silhouettes.
cv::Mat RenderColor(const RayCaster& caster, const Camera& camera,
                    const AlbedoFunction& albedo,
                    const ColorRenderOptions& options,
                    const cv::Mat& background = cv::Mat());

// kPlain: one grey; kRandom: smooth random colour blobs (a studio that is not
// a green screen); kGreen: a chroma-key green with a brightness falloff.
enum class Backdrop { kPlain, kRandom, kGreen };

struct CaptureWriteOptions {
  ColorRenderOptions color;
  Backdrop backdrop = Backdrop::kPlain;
  Eigen::Vector3d backdrop_rgb{0.35, 0.35, 0.37};
  // The person's soft shadows on the floor (the plane under the mesh's
  // lowest point, lit by `color.lighting`). Off for kPlain.
  bool floor_shadows = true;
  // gt/background/<camera>.png: the empty stage (backdrop without person or
  // shadow, its own sensor noise), as a rig records it once. Not for kPlain.
  bool write_plates = true;
  double noise_sigma = 0.0;    // sensor noise, 8-bit levels
  double blur_sigma_px = 0.0;  // optical blur
  uint64_t seed = 0;           // noise and random backdrop
  bool write_gt = true;        // gt/mesh.ply and gt/depth/
  // Rig written to cameras.json (e.g. with calibration error); empty = the
  // rendered rig.
  Rig written_rig;
  // Called after each view with (views done, total).
  std::function<void(int, int)> progress;
  void Check() const;
};

// Linear-light factor in (0, 1] per pixel of `camera` (H x W, CV_32F): the
// share of the floor's light (ambient and `lighting`) that `caster` leaves
// at the floor point each pixel sees; 1 where the ray misses the floor
// plane y = floor_y or hits the person. Soft: lights are 3-degree discs.
cv::Mat FloorShadowFactor(const RayCaster& caster, const Camera& camera,
                          const Lighting& lighting, double floor_y,
                          uint64_t seed);

// Where a writer puts camera `name`'s clean plate.
std::filesystem::path PlateWritePath(const std::filesystem::path& dir,
                                     const std::string& name);

// Renders every camera of `rig` against `caster` (whose geometry 0 is
// `mesh`) and writes the capture into `dir`. Throws Error, before writing
// anything, if a camera does not see the mesh.
void RenderCapture(const RayCaster& caster, const TriangleMesh& mesh,
                   const AlbedoFunction& albedo, const Rig& rig,
                   const std::filesystem::path& dir,
                   const CaptureWriteOptions& options = {});

}  // namespace diffustereo
