#include "diffustereo/render/capture_writer.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "diffustereo/io/capture.h"
#include "diffustereo/io/image.h"
#include "diffustereo/io/mesh_io.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/threads.h"

namespace diffustereo {

void Lighting::Check() const {
  if (!(ambient >= 0) || !(specular >= 0) || !(shininess > 0))
    Fail("lighting: ambient and specular must be >= 0, shininess > 0");
  for (const Light& l : lights)
    if (!(l.direction_to_light.norm() > 0) || !(l.intensity >= 0))
      Fail("lighting: a light needs a direction and intensity >= 0");
}

void ColorRenderOptions::Check() const {
  if (supersample < 1 || supersample > 8)
    Fail("render: supersample must be within 1..8, got {}", supersample);
  lighting.Check();
}

void CaptureWriteOptions::Check() const {
  color.Check();
  if (!(noise_sigma >= 0) || !(blur_sigma_px >= 0))
    Fail("render: noise and blur must be >= 0");
}

namespace {

Eigen::Vector3d SampleTexture(const cv::Mat& texture, double s, double t) {
  // OBJ convention: v = 0 at the bottom row. Bilinear, wrapping in u.
  const double x = (s - std::floor(s)) * texture.cols - 0.5;
  const double y = (1.0 - (t - std::floor(t))) * texture.rows - 0.5;
  const int x0 = static_cast<int>(std::floor(x));
  const int y0 = static_cast<int>(std::floor(y));
  const double fx = x - x0, fy = y - y0;
  Eigen::Vector3d rgb = Eigen::Vector3d::Zero();
  for (int dy = 0; dy < 2; ++dy)
    for (int dx = 0; dx < 2; ++dx) {
      const int xi = ((x0 + dx) % texture.cols + texture.cols) % texture.cols;
      const int yi = std::clamp(y0 + dy, 0, texture.rows - 1);
      const cv::Vec3b bgr = texture.at<cv::Vec3b>(yi, xi);
      const double w = (dx ? fx : 1 - fx) * (dy ? fy : 1 - fy);
      rgb += w * Eigen::Vector3d(bgr[2], bgr[1], bgr[0]) / 255.0;
    }
  // Textures are sRGB; shading works in linear light.
  return rgb.array().pow(2.2).matrix();
}

uint8_t ToSrgb8(double linear) {
  const double v = std::pow(std::clamp(linear, 0.0, 1.0), 1.0 / 2.2);
  return static_cast<uint8_t>(std::lround(255.0 * v));
}

}  // namespace

AlbedoFunction MeshAlbedo(const TriangleMesh& mesh) {
  if (mesh.HasColors()) {
    return [&mesh](int, int f, double u, double v) -> Eigen::Vector3d {
      const Eigen::Vector3d c =
          (1 - u - v) * mesh.vertex_colors.row(mesh.faces(f, 0)).transpose() +
          u * mesh.vertex_colors.row(mesh.faces(f, 1)).transpose() +
          v * mesh.vertex_colors.row(mesh.faces(f, 2)).transpose();
      return c.array().max(0.0).pow(2.2).matrix();
    };
  }
  if (mesh.HasUvs() && !mesh.texture.empty() &&
      mesh.texture.type() == CV_8UC3) {
    return [&mesh](int, int f, double u, double v) {
      const Eigen::Vector2d uv =
          (1 - u - v) * mesh.uvs.row(mesh.face_uvs(f, 0)).transpose() +
          u * mesh.uvs.row(mesh.face_uvs(f, 1)).transpose() +
          v * mesh.uvs.row(mesh.face_uvs(f, 2)).transpose();
      return SampleTexture(mesh.texture, uv.x(), uv.y());
    };
  }
  return [](int, int, double, double) {
    return Eigen::Vector3d(0.45, 0.45, 0.45);
  };
}

cv::Mat RenderColor(const RayCaster& caster, const Camera& camera,
                    const AlbedoFunction& albedo,
                    const ColorRenderOptions& options,
                    const cv::Mat& background) {
  options.Check();
  camera.Check();
  const int w = camera.width, h = camera.height, s = options.supersample;
  DS_CHECK(background.empty() ||
           (background.cols == w && background.rows == h &&
            background.type() == CV_8UC3));
  std::vector<Light> lights = options.lighting.lights;
  for (Light& l : lights) l.direction_to_light.normalize();
  const Eigen::Vector3d center = camera.Center();
  cv::Mat image(h, w, CV_8UC3);
  ParallelFor(
      h,
      [&](int64_t y) {
        for (int x = 0; x < w; ++x) {
          Eigen::Vector3d sum = Eigen::Vector3d::Zero();
          Eigen::Vector3d bg = Eigen::Vector3d::Zero();
          if (!background.empty()) {
            const cv::Vec3b b = background.at<cv::Vec3b>(y, x);
            bg = Eigen::Vector3d(b[2], b[1], b[0]) / 255.0;
            bg = bg.array().pow(2.2).matrix();
          }
          for (int sy = 0; sy < s; ++sy) {
            for (int sx = 0; sx < s; ++sx) {
              const Eigen::Vector2d pixel(x - 0.5 + (sx + 0.5) / s,
                                          y - 0.5 + (sy + 0.5) / s);
              const Eigen::Vector3d dir = camera.PixelRay(pixel);
              const RayHit hit = caster.Cast(center, dir, 1e30, true);
              if (!hit.hit) {
                sum += bg;
                continue;
              }
              const Eigen::Vector3d a =
                  albedo(hit.geometry_id, hit.primitive_id, hit.u, hit.v);
              const Eigen::Vector3d& n = hit.normal_in_world;
              double diffuse = options.lighting.ambient, spec = 0;
              for (const Light& l : lights) {
                const double ndl = n.dot(l.direction_to_light);
                if (ndl <= 0) continue;
                diffuse += l.intensity * ndl;
                if (options.lighting.specular > 0) {
                  const Eigen::Vector3d half =
                      (l.direction_to_light - dir).normalized();
                  spec += l.intensity * std::pow(std::max(0.0, n.dot(half)),
                                                 options.lighting.shininess);
                }
              }
              sum += a * diffuse + Eigen::Vector3d::Constant(
                                       options.lighting.specular * spec);
            }
          }
          sum /= static_cast<double>(s * s);
          image.at<cv::Vec3b>(y, x) =
              cv::Vec3b(ToSrgb8(sum.z()), ToSrgb8(sum.y()), ToSrgb8(sum.x()));
        }
      },
      options.num_threads);
  return image;
}

namespace {

cv::Mat MakeBackdrop(const CaptureWriteOptions& options, int w, int h,
                     int view) {
  cv::Mat backdrop(h, w, CV_8UC3);
  const Eigen::Vector3d rgb = options.backdrop_rgb;
  backdrop.setTo(cv::Scalar(255 * rgb.z(), 255 * rgb.y(), 255 * rgb.x()));
  if (options.backdrop == Backdrop::kRandom) {
    // Smooth random blobs of colour: a studio that is not a green screen.
    cv::Mat small(8, 8, CV_8UC3);
    cv::RNG rng(options.seed * 1000003ull + view);
    rng.fill(small, cv::RNG::UNIFORM, 30, 200);
    cv::resize(small, backdrop, backdrop.size(), 0, 0, cv::INTER_CUBIC);
  }
  return backdrop;
}

}  // namespace

void RenderCapture(const RayCaster& caster, const TriangleMesh& mesh,
                   const AlbedoFunction& albedo, const Rig& rig,
                   const std::filesystem::path& dir,
                   const CaptureWriteOptions& options) {
  options.Check();
  rig.Check();
  const Rig& written =
      options.written_rig.cameras.empty() ? rig : options.written_rig;
  written.Check();
  DS_CHECK(written.cameras.size() == rig.cameras.size());
  RenderOptions render;
  render.normals = false;
  render.ids = false;
  const int total = static_cast<int>(rig.cameras.size());
  // Depth first: every camera must see the mesh before anything is written.
  std::vector<RenderedView> views;
  for (const Camera& camera : rig.cameras) {
    views.push_back(caster.Render(camera, render));
    if (cv::countNonZero(views.back().mask) == 0)
      Fail("camera '{}' does not see the mesh", camera.name);
  }
  for (int i = 0; i < total; ++i) {
    const Camera& camera = rig.cameras[i];
    cv::Mat image =
        RenderColor(caster, camera, albedo, options.color,
                    MakeBackdrop(options, camera.width, camera.height, i));
    if (options.blur_sigma_px > 0)
      cv::GaussianBlur(image, image, cv::Size(0, 0), options.blur_sigma_px);
    if (options.noise_sigma > 0) {
      cv::Mat noise(image.size(), CV_32FC3);
      cv::RNG rng(options.seed * 7919ull + i + 1);
      rng.fill(noise, cv::RNG::NORMAL, 0, options.noise_sigma);
      cv::Mat noisy;
      image.convertTo(noisy, CV_32FC3);
      noisy += noise;
      noisy.convertTo(image, CV_8UC3);  // saturating
    }
    WriteImageAtomic(ImageWritePath(dir, camera.name), image);
    WriteImageAtomic(MaskWritePath(dir, camera.name), views[i].mask);
    if (options.write_gt)
      WriteImageAtomic(GtDepthWritePath(dir, camera.name), views[i].depth_m);
    if (options.progress) options.progress(i + 1, total);
  }
  if (options.write_gt) {
    WriteMesh(dir / "gt" / "mesh.ply", mesh);
    if (!options.written_rig.cameras.empty())
      WriteCamerasJson(rig, dir / "gt" / "cameras_true.json");
  }
  WriteCamerasJson(written, dir / "cameras.json");
}

}  // namespace diffustereo
