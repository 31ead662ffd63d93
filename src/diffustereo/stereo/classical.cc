// Classical baseline: the coarse stage's matcher (ZNCC, semi-global
// aggregation, sub-label parabola, speckle filter) on the pair (m, n), in a
// depth band around the coarse depth it is given. Pixels without a
// confident match keep the coarse flow; the stage's merge of both
// neighbours is the consistency check.
#include "diffustereo/stereo/classical.h"

#include <cmath>

#include "diffustereo/coarse/mvs.h"
#include "diffustereo/geometry/pair_geometry.h"
#include "diffustereo/util/error.h"

namespace diffustereo {

void ClassicalOptions::Check() const {
  if (!(band_m > 0 && band_m <= 0.5))
    Fail("classical: band {} m must be within (0, 0.5]", band_m);
  matcher.Check();
}

PairRefinement RefineClassical(const PairData& pair,
                               const ClassicalOptions& options,
                               cv::Mat* matched) {
  options.Check();
  std::vector<cv::Mat> near, far;
  cv::Mat coarse = pair.coarse_depth.clone();
  coarse.setTo(0, pair.valid == 0);
  DepthBands({coarse}, options.band_m, &near, &far);
  const cv::Mat depth =
      MatchView(pair.m, pair.image_m, {pair.n}, {pair.image_n}, near[0], far[0],
                options.matcher);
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
