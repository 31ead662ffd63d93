#include "diffustereo/geometry/image_sampling.h"

#include <algorithm>
#include <opencv2/imgproc.hpp>

namespace diffustereo {

cv::Mat Gray01(const cv::Mat& bgr) {
  cv::Mat gray, out;
  if (bgr.channels() == 3)
    cv::cvtColor(bgr, gray, cv::COLOR_BGR2GRAY);
  else
    gray = bgr;
  gray.convertTo(out, CV_32F, 1.0 / 255);
  return out;
}

bool SampleBilinear(const cv::Mat& image, double x, double y, double* value) {
  if (!(x >= 0 && y >= 0 && x <= image.cols - 1 && y <= image.rows - 1))
    return false;
  // The last column and row interpolate towards themselves.
  const int x0 = std::min(static_cast<int>(x), std::max(image.cols - 2, 0));
  const int y0 = std::min(static_cast<int>(y), std::max(image.rows - 2, 0));
  const int x1 = std::min(x0 + 1, image.cols - 1);
  const int y1 = std::min(y0 + 1, image.rows - 1);
  const double fx = x - x0, fy = y - y0;
  const float* r0 = image.ptr<float>(y0);
  const float* r1 = image.ptr<float>(y1);
  *value = (1 - fy) * ((1 - fx) * r0[x0] + fx * r0[x1]) +
           fy * ((1 - fx) * r1[x0] + fx * r1[x1]);
  return true;
}

}  // namespace diffustereo
