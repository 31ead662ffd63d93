#include "diffustereo/render/capture_writer.h"

#include <algorithm>
#include <cmath>

#include "diffustereo/io/capture.h"
#include "diffustereo/io/image.h"
#include "diffustereo/io/mesh_io.h"
#include "diffustereo/util/error.h"

namespace diffustereo {

void ShadingOptions::Check() const {
  if (light_directions.size() != light_intensities.size())
    Fail("shading: {} light directions but {} intensities",
         light_directions.size(), light_intensities.size());
}

namespace {

Eigen::Vector3d SampleTexture(const cv::Mat& texture, double s, double t) {
  // OBJ convention: v = 0 at the bottom row. Bilinear, wrapping.
  const double x = (s - std::floor(s)) * texture.cols - 0.5;
  const double y = (1.0 - (t - std::floor(t))) * texture.rows - 0.5;
  const int x0 = static_cast<int>(std::floor(x)),
            y0 = static_cast<int>(std::floor(y));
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
  return rgb;
}

}  // namespace

cv::Mat ShadeView(const RenderedView& view, const TriangleMesh& mesh,
                  const ShadingOptions& options) {
  options.Check();
  DS_CHECK(!view.triangle_id.empty() && !view.normal_in_world.empty());
  const bool textured =
      mesh.HasUvs() && !mesh.texture.empty() && mesh.texture.type() == CV_8UC3;
  cv::Mat image(view.depth_m.size(), CV_8UC3);
  for (int y = 0; y < image.rows; ++y) {
    for (int x = 0; x < image.cols; ++x) {
      Eigen::Vector3d rgb = options.background_rgb;
      const int f = view.triangle_id.at<int>(y, x);
      if (f >= 0 && view.mask.at<uint8_t>(y, x)) {
        const cv::Vec2f b = view.barycentric.at<cv::Vec2f>(y, x);
        const double w0 = 1.0 - b[0] - b[1];
        Eigen::Vector3d albedo = options.default_albedo_rgb;
        if (mesh.HasColors()) {
          albedo = w0 * mesh.vertex_colors.row(mesh.faces(f, 0)).transpose() +
                   b[0] * mesh.vertex_colors.row(mesh.faces(f, 1)).transpose() +
                   b[1] * mesh.vertex_colors.row(mesh.faces(f, 2)).transpose();
        } else if (textured) {
          const Eigen::Vector2d uv =
              w0 * mesh.uvs.row(mesh.face_uvs(f, 0)).transpose() +
              b[0] * mesh.uvs.row(mesh.face_uvs(f, 1)).transpose() +
              b[1] * mesh.uvs.row(mesh.face_uvs(f, 2)).transpose();
          albedo = SampleTexture(mesh.texture, uv.x(), uv.y());
        }
        const cv::Vec3f nv = view.normal_in_world.at<cv::Vec3f>(y, x);
        const Eigen::Vector3d n(nv[0], nv[1], nv[2]);
        double light = options.ambient;
        for (size_t k = 0; k < options.light_directions.size(); ++k)
          light += options.light_intensities[k] *
                   std::max(0.0, n.dot(options.light_directions[k]));
        rgb = albedo * light;
      }
      for (int c = 0; c < 3; ++c) {
        const double value = std::clamp(rgb[2 - c], 0.0, 1.0);
        image.at<cv::Vec3b>(y, x)[c] =
            static_cast<uint8_t>(std::lround(255.0 * value));
      }
    }
  }
  return image;
}

void RenderCapture(const TriangleMesh& mesh, const Rig& rig,
                   const std::filesystem::path& dir,
                   const CaptureWriteOptions& options) {
  rig.Check();
  const RayCaster caster(mesh);
  RenderOptions render;
  render.smooth_normals = true;
  const int total = static_cast<int>(rig.cameras.size());
  for (int i = 0; i < total; ++i) {
    const Camera& camera = rig.cameras[i];
    const RenderedView view = caster.Render(camera, render);
    if (cv::countNonZero(view.mask) == 0)
      Fail("camera '{}' does not see the mesh", camera.name);
    WriteImageAtomic(ImageWritePath(dir, camera.name),
                     ShadeView(view, mesh, options.shading));
    WriteImageAtomic(MaskWritePath(dir, camera.name), view.mask);
    if (options.write_gt)
      WriteImageAtomic(GtDepthWritePath(dir, camera.name), view.depth_m);
    if (options.progress) options.progress(i + 1, total);
  }
  if (options.write_gt) WriteMesh(dir / "gt" / "mesh.ply", mesh);
  WriteCamerasJson(rig, dir / "cameras.json");
}

}  // namespace diffustereo
