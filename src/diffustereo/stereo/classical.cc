// Classical baseline: for every pixel, ZNCC of a window around it in m
// against windows along the epipolar line in n (around the coarse flow),
// best integer offset then a parabola through its neighbours.
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "diffustereo/stereo/stereo.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/threads.h"

namespace diffustereo {

void ClassicalOptions::Check() const {
  if (!(search_px > 0 && search_px <= 256))
    Fail("classical: search range must be within (0, 256] px");
  if (patch_radius < 1 || patch_radius > 15)
    Fail("classical: patch radius must be within 1..15");
}

namespace {

inline float Bilinear(const cv::Mat& img, double x, double y) {
  if (!(x >= 0 && y >= 0 && x <= img.cols - 1 && y <= img.rows - 1))
    return std::numeric_limits<float>::quiet_NaN();
  const int x0 = std::min(static_cast<int>(x), img.cols - 2);
  const int y0 = std::min(static_cast<int>(y), img.rows - 2);
  const double fx = x - x0, fy = y - y0;
  const float* r0 = img.ptr<float>(y0);
  const float* r1 = img.ptr<float>(y0 + 1);
  return static_cast<float>((1 - fy) * ((1 - fx) * r0[x0] + fx * r0[x0 + 1]) +
                            fy * ((1 - fx) * r1[x0] + fx * r1[x0 + 1]));
}

}  // namespace

PairRefinement RefineClassical(const PairData& pair,
                               const ClassicalOptions& options,
                               cv::Mat* zncc_out) {
  options.Check();
  cv::Mat grey_m, grey_n;
  cv::cvtColor(pair.image_m, grey_m, cv::COLOR_BGR2GRAY);
  cv::cvtColor(pair.image_n, grey_n, cv::COLOR_BGR2GRAY);
  grey_m.convertTo(grey_m, CV_32F);
  grey_n.convertTo(grey_n, CV_32F);
  const int r = options.patch_radius, w = 2 * r + 1;
  const int steps = static_cast<int>(std::ceil(options.search_px));
  cv::Mat residual = cv::Mat::zeros(pair.flow.size(), CV_32F);
  cv::Mat best_zncc = cv::Mat::zeros(pair.flow.size(), CV_32F);
  ParallelFor(pair.flow.rows, [&](int64_t y) {
    std::vector<float> ref(w * w), cand(w * w);
    std::vector<double> score(2 * steps + 1);
    for (int x = 0; x < pair.flow.cols; ++x) {
      if (!pair.valid.at<uint8_t>(y, x)) continue;
      if (x < r || y < r || x >= grey_m.cols - r || y >= grey_m.rows - r)
        continue;
      double mean = 0;
      for (int dy = -r, k = 0; dy <= r; ++dy)
        for (int dx = -r; dx <= r; ++dx, ++k) {
          ref[k] = grey_m.at<float>(y + dy, x + dx);
          mean += ref[k];
        }
      mean /= w * w;
      double var = 0;
      for (float& v : ref) {
        v -= static_cast<float>(mean);
        var += v * v;
      }
      if (var < 1e-6 * w * w) continue;  // textureless: keep the coarse flow
      const cv::Vec2f f = pair.flow.at<cv::Vec2f>(y, x);
      const cv::Vec2f e = pair.epipolar.at<cv::Vec2f>(y, x);
      int best = -1;
      for (int s = -steps; s <= steps; ++s) {
        const double qx = x + f[0] + s * e[0], qy = y + f[1] + s * e[1];
        double cm = 0;
        bool inside = true;
        for (int dy = -r, k = 0; dy <= r && inside; ++dy)
          for (int dx = -r; dx <= r; ++dx, ++k) {
            cand[k] = Bilinear(grey_n, qx + dx, qy + dy);
            if (std::isnan(cand[k])) {
              inside = false;
              break;
            }
            cm += cand[k];
          }
        double z = -2;
        if (inside) {
          cm /= w * w;
          double cv = 0, cross = 0;
          for (int k = 0; k < w * w; ++k) {
            const double c = cand[k] - cm;
            cv += c * c;
            cross += c * ref[k];
          }
          z = cv > 1e-9 ? cross / std::sqrt(cv * var) : -2;
        }
        score[s + steps] = z;
        if (best < 0 || z > score[best]) best = s + steps;
      }
      if (best < 0 || score[best] < options.min_zncc) continue;
      double offset = 0;
      if (best > 0 && best < 2 * steps) {
        const double a = score[best - 1], b = score[best], c = score[best + 1];
        const double denom = a - 2 * b + c;
        if (denom < 0) offset = 0.5 * (a - c) / denom;
      }
      residual.at<float>(y, x) = static_cast<float>(best - steps + offset);
      best_zncc.at<float>(y, x) = static_cast<float>(score[best]);
    }
  });
  if (zncc_out) *zncc_out = best_zncc;
  return FinishRefinement(pair, residual);
}

}  // namespace diffustereo
