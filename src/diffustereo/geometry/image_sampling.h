// Image values for matching: grey levels, bilinear samples and the
// zero-mean normalised cross-correlation (ZNCC) of two windows.
#pragma once

#include <cmath>
#include <opencv2/core.hpp>

namespace diffustereo {

// Grey in [0, 1] (CV_32F) of a BGR8 or grey 8-bit image.
cv::Mat Gray01(const cv::Mat& bgr);

// Bilinear sample of a CV_32F image at subpixel (x, y), pixel centres at
// integers; false (and `value` untouched) outside [0, cols-1] x [0, rows-1].
bool SampleBilinear(const cv::Mat& image, double x, double y, double* value);

// ZNCC of windows a and b from their moments: means, variances and the mean
// of the product. `epsilon` keeps flat windows finite.
template <typename T>
T ZnccFromMoments(T mean_a, T mean_b, T var_a, T var_b, T mean_ab,
                  T epsilon = 0) {
  return (mean_ab - mean_a * mean_b) / std::sqrt(var_a * var_b + epsilon);
}

}  // namespace diffustereo
