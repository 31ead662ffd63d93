#include "diffustereo/render/capture_writer.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <random>

#include "diffustereo/io/capture.h"
#include "diffustereo/io/image.h"
#include "diffustereo/io/mesh_io.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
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
    cv::Mat small(8, 8, CV_8UC3);
    cv::RNG rng(options.seed * 1000003ull + view);
    rng.fill(small, cv::RNG::UNIFORM, 30, 200);
    cv::resize(small, backdrop, backdrop.size(), 0, 0, cv::INTER_CUBIC);
  } else if (options.backdrop == Backdrop::kGreen) {
    // Studio green, brighter at the top (the screen's lights) and with a
    // slow sideways falloff, so a key cannot be one fixed colour.
    cv::RNG rng(options.seed * 1000003ull + view);
    const double tilt = rng.uniform(-0.15, 0.15);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const double g = 0.85 - 0.3 * y / h + tilt * (x - 0.5 * w) / w;
        backdrop.at<cv::Vec3b>(y, x) =
            cv::Vec3b(cv::saturate_cast<uint8_t>(255 * 0.20 * g),
                      cv::saturate_cast<uint8_t>(255 * 0.72 * g),
                      cv::saturate_cast<uint8_t>(255 * 0.16 * g));
      }
  }
  return backdrop;
}

// Scales an sRGB8 image's linear light by `factor` (CV_32F, same size).
void Darken(cv::Mat& image, const cv::Mat& factor) {
  for (int y = 0; y < image.rows; ++y)
    for (int x = 0; x < image.cols; ++x) {
      const float f = factor.at<float>(y, x);
      if (f >= 1.f) continue;
      cv::Vec3b& p = image.at<cv::Vec3b>(y, x);
      for (int c = 0; c < 3; ++c)
        p[c] = ToSrgb8(std::pow(p[c] / 255.0, 2.2) * f);
    }
}

void BlurAndNoise(cv::Mat& image, const CaptureWriteOptions& options,
                  uint64_t noise_seed) {
  if (options.blur_sigma_px > 0)
    cv::GaussianBlur(image, image, cv::Size(0, 0), options.blur_sigma_px);
  if (options.noise_sigma > 0) {
    cv::Mat noise(image.size(), CV_32FC3);
    cv::RNG rng(noise_seed);
    rng.fill(noise, cv::RNG::NORMAL, 0, options.noise_sigma);
    cv::Mat noisy;
    image.convertTo(noisy, CV_32FC3);
    noisy += noise;
    noisy.convertTo(image, CV_8UC3);  // saturating
  }
}

// Unit vector within `radius` radians of unit `axis`, from two uniforms.
Eigen::Vector3d InCone(const Eigen::Vector3d& axis, double radius, double u1,
                       double u2) {
  const Eigen::Vector3d a = std::abs(axis.x()) < 0.9 ? Eigen::Vector3d::UnitX()
                                                     : Eigen::Vector3d::UnitY();
  const Eigen::Vector3d b1 = axis.cross(a).normalized(), b2 = axis.cross(b1);
  const double r = radius * std::sqrt(u1), phi = 2 * M_PI * u2;
  return (axis + r * std::cos(phi) * b1 + r * std::sin(phi) * b2).normalized();
}

}  // namespace

cv::Mat FloorShadowFactor(const RayCaster& caster, const Camera& camera,
                          const Lighting& lighting, double floor_y,
                          uint64_t seed) {
  // Soft shadows are smooth: shade every 4th pixel, interpolate the rest.
  constexpr int kStep = 4, kLightSamples = 24, kAmbientSamples = 32;
  constexpr double kLightRadius = 3.0 * M_PI / 180, kAmbientReach = 1.5;
  const int sw = (camera.width + kStep - 1) / kStep;
  const int sh = (camera.height + kStep - 1) / kStep;
  const Eigen::Vector3d up = Eigen::Vector3d::UnitY();
  const Eigen::Vector3d center = camera.Center();
  double full = lighting.ambient;
  for (const Light& l : lighting.lights)
    full += l.intensity * std::max(0.0, l.direction_to_light.normalized().y());
  cv::Mat small(sh, sw, CV_32F, cv::Scalar(1));
  if (!(full > 0)) return cv::Mat(camera.height, camera.width, CV_32F, 1.f);
  ParallelFor(sh, [&](int64_t sy) {
    for (int sx = 0; sx < sw; ++sx) {
      const Eigen::Vector2d pixel(kStep * sx + 0.5 * (kStep - 1),
                                  kStep * sy + 0.5 * (kStep - 1));
      const Eigen::Vector3d dir = camera.PixelRay(pixel);
      if (dir.y() > -1e-6) continue;
      const double t = (floor_y - center.y()) / dir.y();
      if (t <= 0 || caster.Cast(center, dir, t).hit) continue;
      const Eigen::Vector3d p = center + t * dir + 1e-4 * up;
      std::mt19937_64 rng(seed * 0x9E3779B97F4A7C15ull + sy * sw + sx);
      std::uniform_real_distribution<double> u(0, 1);
      double lit = 0;
      for (const Light& l : lighting.lights) {
        const Eigen::Vector3d axis = l.direction_to_light.normalized();
        if (axis.y() <= 0) continue;
        int free = 0;
        for (int k = 0; k < kLightSamples; ++k) {
          // Stratified in the disc's angle: less Monte-Carlo speckle.
          const double u1 = u(rng), u2 = (k + u(rng)) / kLightSamples;
          free += !caster.Cast(p, InCone(axis, kLightRadius, u1, u2)).hit;
        }
        lit += l.intensity * axis.y() * free / kLightSamples;
      }
      int open = 0;
      for (int k = 0; k < kAmbientSamples; ++k) {
        // Cosine-weighted directions over the floor's hemisphere.
        const double u1 = (k + u(rng)) / kAmbientSamples, u2 = u(rng);
        const double r = std::sqrt(u1), phi = 2 * M_PI * u2;
        const Eigen::Vector3d d(r * std::cos(phi), std::sqrt(1 - u1),
                                r * std::sin(phi));
        open += !caster.Cast(p, d, kAmbientReach).hit;
      }
      lit += lighting.ambient * open / kAmbientSamples;
      small.at<float>(sy, sx) = static_cast<float>(std::min(1.0, lit / full));
    }
  });
  // Real penumbrae are smooth; what is left of the sampling noise is not.
  cv::GaussianBlur(small, small, cv::Size(0, 0), 1.0);
  cv::Mat factor;
  cv::resize(small, factor, cv::Size(sw * kStep, sh * kStep), 0, 0,
             cv::INTER_LINEAR);
  return factor(cv::Rect(0, 0, camera.width, camera.height)).clone();
}

fs::path PlateWritePath(const fs::path& dir, const std::string& name) {
  return dir / "gt" / "background" / (name + ".png");
}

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
  const bool staged = options.backdrop != Backdrop::kPlain;
  const double floor_y = mesh.MinCorner().y();
  for (int i = 0; i < total; ++i) {
    const Camera& camera = rig.cameras[i];
    const cv::Mat plate = MakeBackdrop(options, camera.width, camera.height, i);
    cv::Mat backdrop = plate.clone();
    if (staged && options.floor_shadows)
      Darken(backdrop, FloorShadowFactor(caster, camera, options.color.lighting,
                                         floor_y, options.seed + i));
    cv::Mat image =
        RenderColor(caster, camera, albedo, options.color, backdrop);
    BlurAndNoise(image, options, options.seed * 7919ull + i + 1);
    if (staged && options.write_plates) {
      cv::Mat empty = plate.clone();
      BlurAndNoise(empty, options, options.seed * 7919ull + i + 1 + 5003);
      WriteImageAtomic(PlateWritePath(dir, camera.name), empty);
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
