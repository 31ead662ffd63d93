// The photo-consistency gate: a refinement replaces the coarse flow only
// where the images agree better at the refined match than at the coarse one.
#include "diffustereo/stereo/photo_gate.h"

#include <cmath>
#include <opencv2/imgproc.hpp>

#include "diffustereo/geometry/image_sampling.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/threads.h"

namespace diffustereo {

namespace {

struct WindowScore {
  double zncc_coarse = 0, zncc_refined = 0, std_m = 0;
  bool ok = false;
};

// ZNCC of m's window at (x, y) against n at every window pixel's own coarse
// flow (so the window follows the coarse surface's perspective), shifted
// along its epipolar direction by 0 and by `residual`.
WindowScore ScoreWindow(const PairData& pair, const cv::Mat& grey_m,
                        const cv::Mat& grey_n, int x, int y, float residual,
                        int radius) {
  double sm = 0, smm = 0, sa = 0, saa = 0, sma = 0, sb = 0, sbb = 0, smb = 0;
  int count = 0;
  for (int dy = -radius; dy <= radius; ++dy)
    for (int dx = -radius; dx <= radius; ++dx) {
      const int u = x + dx, v = y + dy;
      if (u < 0 || v < 0 || u >= grey_m.cols || v >= grey_m.rows ||
          !pair.valid.at<uint8_t>(v, u))
        continue;
      // The flow is a displacement: (u, v) + flow is the match in n.
      const cv::Vec2f f = pair.flow.at<cv::Vec2f>(v, u);
      const cv::Vec2f e = pair.epipolar.at<cv::Vec2f>(v, u);
      const float qx = u + f[0], qy = v + f[1];
      double a, b;
      if (!SampleBilinear(grey_n, qx, qy, &a) ||
          !SampleBilinear(grey_n, qx + e[0] * residual, qy + e[1] * residual,
                          &b))
        continue;
      const double g = grey_m.at<float>(v, u);
      sm += g, smm += g * g;
      sa += a, saa += a * a, sma += g * a;
      sb += b, sbb += b * b, smb += g * b;
      ++count;
    }
  WindowScore s;
  const int full = (2 * radius + 1) * (2 * radius + 1);
  if (count < full / 2) return s;
  const double n = count;
  const double vm = smm / n - (sm / n) * (sm / n);
  const double va = saa / n - (sa / n) * (sa / n);
  const double vb = sbb / n - (sb / n) * (sb / n);
  s.std_m = std::sqrt(std::max(vm, 0.0));
  constexpr double kTiny = 1e-8;
  s.zncc_coarse = ZnccFromMoments(sm / n, sa / n, vm, va, sma / n, kTiny);
  s.zncc_refined = ZnccFromMoments(sm / n, sb / n, vm, vb, smb / n, kTiny);
  s.ok = true;
  return s;
}

}  // namespace

void PhotoGateOptions::Check() const {
  if (window_radius < 1 || window_radius > 10)
    Fail("photo gate: window radius {} must be within 1..10", window_radius);
  if (!(margin >= 0 && margin < 2))
    Fail("photo gate: margin {} must be within [0, 2)", margin);
  if (!(min_texture >= 0)) Fail("photo gate: min texture must be >= 0");
  if (!(min_zncc >= -1 && min_zncc <= 1))
    Fail("photo gate: min ZNCC {} must be within [-1, 1]", min_zncc);
  if (!(min_residual_px >= 0)) Fail("photo gate: min residual must be >= 0");
}

bool PhotoGateApplies(bool enabled, StereoMethod method) {
  return enabled && (method == StereoMethod::kDiffusion ||
                     method == StereoMethod::kNoDiff);
}

nlohmann::json PhotoGateSettings(bool enabled, StereoMethod method,
                                 const PhotoGateOptions& options) {
  if (!PhotoGateApplies(enabled, method)) return false;
  return {{"margin", options.margin},
          {"min_zncc", options.min_zncc},
          {"min_texture", options.min_texture},
          {"window_radius", options.window_radius},
          {"min_residual_px", options.min_residual_px}};
}

PhotoGateReport GateByPhotoConsistency(const PairData& pair,
                                       const PhotoGateOptions& options,
                                       PairRefinement* refined) {
  options.Check();
  DS_CHECK(refined && refined->residual_px.size() == pair.valid.size());
  const cv::Mat grey_m = Gray01(pair.image_m), grey_n = Gray01(pair.image_n);
  cv::Mat residual = refined->residual_px.clone();
  const int rows = residual.rows, cols = residual.cols;
  std::vector<int> moved(rows, 0), kept(rows, 0);
  ParallelFor(rows, [&](int64_t yy) {
    const int y = static_cast<int>(yy);
    float* r = residual.ptr<float>(y);
    for (int x = 0; x < cols; ++x) {
      if (!pair.valid.at<uint8_t>(y, x) ||
          std::abs(r[x]) <= options.min_residual_px)
        continue;
      ++moved[y];
      const WindowScore s =
          ScoreWindow(pair, grey_m, grey_n, x, y, r[x], options.window_radius);
      if (s.ok && s.std_m >= options.min_texture &&
          s.zncc_refined >= s.zncc_coarse + options.margin &&
          s.zncc_refined >= options.min_zncc) {
        ++kept[y];
      } else {
        r[x] = 0;
      }
    }
  });
  PhotoGateReport report;
  for (int y = 0; y < rows; ++y)
    report.moved += moved[y], report.kept += kept[y];
  *refined = FinishRefinement(pair, residual);
  return report;
}

}  // namespace diffustereo
