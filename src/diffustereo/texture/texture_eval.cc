#include "diffustereo/texture/texture_eval.h"

#include <cmath>

#include "diffustereo/render/capture_writer.h"
#include "diffustereo/render/ray_caster.h"
#include "diffustereo/texture/seam_leveling.h"
#include "diffustereo/util/error.h"

namespace diffustereo {

cv::Mat RenderMeshColors(const TriangleMesh& mesh, const Camera& camera,
                         int supersample) {
  const RayCaster caster(mesh);
  ColorRenderOptions options;
  options.supersample = supersample;
  options.lighting.lights.clear();
  options.lighting.ambient = 1.0;  // albedo out as it went in
  return RenderColor(caster, camera, MeshAlbedo(mesh), options);
}

double MaskedPsnr(const cv::Mat& a, const cv::Mat& b, const cv::Mat& mask) {
  if (a.size() != b.size() || a.type() != CV_8UC3 || b.type() != CV_8UC3 ||
      (!mask.empty() && (mask.size() != a.size() || mask.type() != CV_8U)))
    Fail("psnr: images must be BGR8 of one size, the mask 8-bit of that size");
  double sum = 0;
  int64_t n = 0;
  for (int y = 0; y < a.rows; ++y)
    for (int x = 0; x < a.cols; ++x) {
      if (!mask.empty() && !mask.at<uint8_t>(y, x)) continue;
      const cv::Vec3b& p = a.at<cv::Vec3b>(y, x);
      const cv::Vec3b& q = b.at<cv::Vec3b>(y, x);
      for (int c = 0; c < 3; ++c) sum += std::pow(double(p[c]) - q[c], 2);
      n += 3;
    }
  if (n == 0) Fail("psnr: the mask is empty");
  const double mse = std::max(sum / n, 1e-10);
  return 10 * std::log10(255.0 * 255.0 / mse);
}

TriangleMesh ColorVerticesFromViews(const std::vector<TextureView>& views,
                                    const TriangleMesh& mesh,
                                    const ViewSelectionOptions& options) {
  const int nv = static_cast<int>(views.size());
  const std::vector<float> quality =
      ComputeFaceViewQuality(views, mesh, options);
  // Weight of view v at vertex i: the sum of its qualities over i's faces.
  std::vector<double> weight(static_cast<size_t>(mesh.NumVertices()) * nv, 0);
  for (int f = 0; f < mesh.NumFaces(); ++f)
    for (int v = 0; v < nv; ++v)
      for (int k = 0; k < 3; ++k)
        weight[size_t(mesh.faces(f, k)) * nv + v] +=
            quality[size_t(f) * nv + v];
  TriangleMesh out;
  out.vertices = mesh.vertices;
  out.faces = mesh.faces;
  out.vertex_colors.resize(mesh.NumVertices(), 3);
  std::vector<bool> seen(mesh.NumVertices(), false);
  Eigen::Vector3d total = Eigen::Vector3d::Zero();
  int total_n = 0;
  for (int i = 0; i < mesh.NumVertices(); ++i) {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    double w = 0;
    for (int v = 0; v < nv; ++v) {
      const double wv = weight[size_t(i) * nv + v];
      if (!(wv > 0)) continue;
      const Eigen::Vector3d bgr =
          SampleBgr(views[v].image,
                    views[v].camera.Project(mesh.vertices.row(i).transpose()));
      sum += wv * Eigen::Vector3d(bgr[2], bgr[1], bgr[0]) / 255.0;
      w += wv;
    }
    if (w > 0) {
      out.vertex_colors.row(i) = (sum / w).transpose();
      seen[i] = true;
      total += sum / w;
      ++total_n;
    }
  }
  const Eigen::Vector3d mean = total_n ? Eigen::Vector3d(total / total_n)
                                       : Eigen::Vector3d::Constant(0.5);
  for (int i = 0; i < mesh.NumVertices(); ++i)
    if (!seen[i]) out.vertex_colors.row(i) = mean.transpose();
  return out;
}

}  // namespace diffustereo
