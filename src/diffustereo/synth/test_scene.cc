#include "diffustereo/synth/test_scene.h"

#include <Eigen/Geometry>

#include "diffustereo/geometry/primitives.h"
#include "diffustereo/render/capture_writer.h"
#include "diffustereo/render/ray_caster.h"
#include "diffustereo/synth/noise.h"

namespace diffustereo {

Rig TestRing(int cameras, int size) {
  RingRigOptions ring;
  ring.num_cameras = cameras;
  ring.width = ring.height = size;
  ring.radius_m = 2.0;
  ring.height_m = ring.target.y();
  ring.fov_deg = 22;
  return MakeRingRig(ring);
}

TestScene RenderTestScene(const Rig& rig, const TriangleMesh& mesh,
                          const TestSceneOptions& options) {
  TestScene s{rig, mesh, {}, {}, {}};
  const RayCaster caster(mesh);
  ColorRenderOptions color;
  color.supersample = options.supersample;
  color.lighting.lights = {{options.light.normalized(), 0.6}};
  color.lighting.ambient = 0.4;
  const AlbedoFunction albedo = [&](int, int f, double a, double b) {
    if (!options.textured) return Eigen::Vector3d(0.6, 0.5, 0.45);
    const Eigen::Vector3d p =
        (1 - a - b) * mesh.vertices.row(mesh.faces(f, 0)).transpose() +
        a * mesh.vertices.row(mesh.faces(f, 1)).transpose() +
        b * mesh.vertices.row(mesh.faces(f, 2)).transpose();
    const double t = 0.5 + 0.45 * Fbm(p / options.texture_scale_m, 7, 4);
    return Eigen::Vector3d(t, 0.8 * t + 0.1, 1 - t);
  };
  RenderOptions render;
  render.normals = render.ids = false;
  cv::RNG rng(options.noise_seed);
  for (const Camera& c : rig.cameras) {
    cv::Mat image = RenderColor(caster, c, albedo, color);
    if (options.noise_sigma > 0) {
      cv::Mat noise(image.size(), CV_16SC3), noisy;
      rng.fill(noise, cv::RNG::NORMAL, 0, options.noise_sigma);
      image.convertTo(noisy, CV_16SC3);
      noisy += noise;
      noisy.convertTo(image, CV_8UC3);
    }
    s.images.push_back(image);
    const RenderedView v = caster.Render(c, render);
    s.masks.push_back(v.mask);
    s.depth_m.push_back(v.depth_m);
  }
  return s;
}

}  // namespace diffustereo
