// Classical baseline: the coarse stage's matcher (ZNCC, semi-global
// aggregation, sub-label parabola, speckle filter) on the pair (m, n), in a
// depth band around the coarse depth it is given. Pixels without a
// confident match keep the coarse flow; the stage's merge of both
// neighbours is the consistency check.
#include "diffustereo/stereo/classical.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "diffustereo/coarse/mvs.h"
#include "diffustereo/geometry/pair_geometry.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/threads.h"

namespace diffustereo {

void ClassicalOptions::Check() const {
  if (!(band_m > 0 && band_m <= 0.5))
    Fail("classical: band {} m must be within (0, 0.5]", band_m);
  if (coarse_side_px < 64)
    Fail("classical: coarse pass size {} px must be at least 64",
         coarse_side_px);
  if (!(fine_band_m > 0 && fine_band_m <= 0.1))
    Fail("classical: fine band {} m must be within (0, 0.1]", fine_band_m);
  if (fine_window_radius < 1 || fine_window_radius > 15)
    Fail("classical: fine window radius {} must be within 1..15",
         fine_window_radius);
  matcher.Check();
}

cv::Mat UpsampleDepth(const cv::Mat& depth_m, cv::Size size,
                      double max_step_m) {
  DS_CHECK(depth_m.type() == CV_32F && !depth_m.empty());
  cv::Mat out(size, CV_32F, cv::Scalar(0));
  const double sx = static_cast<double>(depth_m.cols) / size.width;
  const double sy = static_cast<double>(depth_m.rows) / size.height;
  const int w = depth_m.cols, h = depth_m.rows;
  ParallelFor(size.height, [&](int64_t y) {
    // Pixel centres at integers: u' + 0.5 = s (u + 0.5).
    const double v = std::clamp((y + 0.5) * sy - 0.5, 0.0, h - 1.0);
    const int y0 = std::min(static_cast<int>(v), std::max(h - 2, 0));
    const int y1 = std::min(y0 + 1, h - 1);
    const double fy = v - y0;
    const int yn = fy < 0.5 ? y0 : y1;
    float* row = out.ptr<float>(static_cast<int>(y));
    for (int x = 0; x < size.width; ++x) {
      const double u = std::clamp((x + 0.5) * sx - 0.5, 0.0, w - 1.0);
      const int x0 = std::min(static_cast<int>(u), std::max(w - 2, 0));
      const int x1 = std::min(x0 + 1, w - 1);
      const double fx = u - x0;
      const float nearest = depth_m.at<float>(yn, fx < 0.5 ? x0 : x1);
      if (!(nearest > 0)) continue;
      const float a = depth_m.at<float>(y0, x0), b = depth_m.at<float>(y0, x1),
                  c = depth_m.at<float>(y1, x0), d = depth_m.at<float>(y1, x1);
      const float lo = std::min({a, b, c, d}), hi = std::max({a, b, c, d});
      row[x] = lo > 0 && hi - lo <= max_step_m
                   ? static_cast<float>((1 - fy) * ((1 - fx) * a + fx * b) +
                                        fy * ((1 - fx) * c + fx * d))
                   : nearest;
    }
  });
  return out;
}

namespace {

// The matcher's depth of m in a band of +- half_width_m around `centre_m`
// (0 = no search there).
cv::Mat MatchAround(const Camera& m, const cv::Mat& image_m, const Camera& n,
                    const cv::Mat& image_n, const cv::Mat& centre_m,
                    double half_width_m, const MvsOptions& matcher) {
  std::vector<cv::Mat> near, far;
  DepthBands({centre_m}, half_width_m, &near, &far);
  return MatchView(m, image_m, {n}, {image_n}, near[0], far[0], matcher);
}

// Coarse to fine (see the header). Only what the full resolution matches
// is kept: the first pass's depth alone is no better than the coarse
// surface (results.md, "4K captures").
cv::Mat MatchCoarseToFine(const PairData& pair, const cv::Mat& coarse,
                          const ClassicalOptions& options) {
  const Camera m =
      ScaledCamera(pair.m, ScaleToFit(pair.m, options.coarse_side_px));
  const Camera n =
      ScaledCamera(pair.n, ScaleToFit(pair.n, options.coarse_side_px));
  cv::Mat image_m, image_n, coarse_small;
  cv::resize(pair.image_m, image_m, cv::Size(m.width, m.height), 0, 0,
             cv::INTER_AREA);
  cv::resize(pair.image_n, image_n, cv::Size(n.width, n.height), 0, 0,
             cv::INTER_AREA);
  // Nearest: a band is never centred between two surfaces.
  cv::resize(coarse, coarse_small, image_m.size(), 0, 0, cv::INTER_NEAREST);
  cv::Mat first =
      UpsampleDepth(MatchAround(m, image_m, n, image_n, coarse_small,
                                options.band_m, options.matcher),
                    coarse.size(), options.fine_band_m);
  first.setTo(0, coarse <= 0);
  MvsOptions fine = options.matcher;
  fine.window_radius = options.fine_window_radius;
  // Around the first pass's depth where it matched, else around the coarse
  // depth (most of it within the band): 4x finer texture decides there too.
  coarse.copyTo(first, first <= 0);
  return MatchAround(pair.m, pair.image_m, pair.n, pair.image_n, first,
                     options.fine_band_m, fine);
}

}  // namespace

PairRefinement RefineClassical(const PairData& pair,
                               const ClassicalOptions& options,
                               cv::Mat* matched) {
  options.Check();
  cv::Mat coarse = pair.coarse_depth.clone();
  coarse.setTo(0, pair.valid == 0);
  const bool coarse_to_fine =
      std::max(pair.m.width, pair.m.height) > options.coarse_side_px;
  const cv::Mat depth =
      coarse_to_fine ? MatchCoarseToFine(pair, coarse, options)
                     : MatchAround(pair.m, pair.image_m, pair.n, pair.image_n,
                                   coarse, options.band_m, options.matcher);
  cv::Mat residual(pair.valid.size(), CV_32F, cv::Scalar(0));
  for (int y = 0; y < depth.rows; ++y)
    for (int x = 0; x < depth.cols; ++x) {
      const float d = depth.at<float>(y, x);
      if (!(d > 0) || !pair.valid.at<uint8_t>(y, x)) continue;
      const Eigen::Vector2d flow = FlowAt(pair.m, pair.n, {x, y}, d);
      const cv::Vec2f c = pair.flow.at<cv::Vec2f>(y, x);
      const cv::Vec2f e = pair.epipolar.at<cv::Vec2f>(y, x);
      residual.at<float>(y, x) = static_cast<float>((flow.x() - c[0]) * e[0] +
                                                    (flow.y() - c[1]) * e[1]);
    }
  if (matched) *matched = (depth > 0) & (pair.valid > 0);
  return FinishRefinement(pair, residual);
}

}  // namespace diffustereo
