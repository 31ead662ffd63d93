#include "diffustereo/texture/texture_eval.h"

#include <cmath>

#include "diffustereo/render/capture_writer.h"
#include "diffustereo/render/ray_caster.h"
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

}  // namespace diffustereo
