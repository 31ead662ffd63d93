// Pair preparation and flow -> depth (torch-free).
#include "diffustereo/stereo/pair_data.h"

#include <atomic>
#include <cmath>

#include "diffustereo/geometry/pair_geometry.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/threads.h"

namespace diffustereo {

PairData MakePairData(const Camera& m, const Camera& n, const cv::Mat& image_m,
                      const cv::Mat& image_n, const cv::Mat& mask_m,
                      const cv::Mat& coarse_depth_m, const cv::Mat& gt_depth_m,
                      const cv::Mat& gt_depth_n, double beta_m,
                      double visibility_tolerance_m) {
  DS_CHECK(image_m.type() == CV_8UC3 && image_n.type() == CV_8UC3);
  DS_CHECK(image_m.cols == m.width && image_m.rows == m.height);
  DS_CHECK(image_n.cols == n.width && image_n.rows == n.height);
  static std::atomic<uint64_t> next_serial{1};
  PairData pair;
  pair.serial = next_serial++;
  pair.m = m;
  pair.n = n;
  pair.image_m = image_m;
  pair.image_n = image_n;
  pair.coarse_depth = coarse_depth_m;
  const PairMaps maps = ComputePairMaps(m, n, coarse_depth_m, beta_m);
  pair.flow = maps.flow;
  pair.epipolar = maps.epipolar;
  pair.valid = maps.valid.clone();
  if (!mask_m.empty()) pair.valid &= (mask_m > 127);
  if (!gt_depth_m.empty() && !gt_depth_n.empty()) {
    const PairMaps gt = ComputePairMaps(m, n, gt_depth_m, beta_m);
    const cv::Mat visible =
        VisibilityMask(m, gt_depth_m, n, gt_depth_n, visibility_tolerance_m);
    pair.gt_residual = cv::Mat::zeros(m.height, m.width, CV_32F);
    pair.gt_weight = pair.valid & gt.valid & visible;
    for (int y = 0; y < m.height; ++y)
      for (int x = 0; x < m.width; ++x) {
        if (!pair.gt_weight.at<uint8_t>(y, x)) continue;
        const cv::Vec2f d =
            gt.flow.at<cv::Vec2f>(y, x) - pair.flow.at<cv::Vec2f>(y, x);
        const cv::Vec2f e = pair.epipolar.at<cv::Vec2f>(y, x);
        pair.gt_residual.at<float>(y, x) = d.dot(e);
      }
  }
  return pair;
}

void AddThirdView(const Camera& o, const cv::Mat& image_o,
                  const cv::Mat& coarse_depth_o, PairData* pair,
                  double visibility_tolerance_m) {
  DS_CHECK(image_o.type() == CV_8UC3 && image_o.cols == o.width &&
           image_o.rows == o.height);
  DS_CHECK(coarse_depth_o.type() == CV_32F &&
           coarse_depth_o.size() == image_o.size());
  const Camera& m = pair->m;
  pair->o = o;
  pair->image_o = image_o;
  pair->flow_o = cv::Mat::zeros(m.height, m.width, CV_32FC2);
  pair->step_o = cv::Mat::zeros(m.height, m.width, CV_32FC2);
  pair->seen_o = VisibilityMask(m, pair->coarse_depth, o, coarse_depth_o,
                                visibility_tolerance_m) &
                 pair->valid;
  // The depths of residuals -+kSpan px along e, by triangulation with n.
  constexpr double kSpan = 8;
  ParallelFor(m.height, [&](int64_t y) {
    for (int x = 0; x < m.width; ++x) {
      if (!pair->valid.at<uint8_t>(y, x)) continue;
      const Eigen::Vector2d p(x, y);
      const cv::Vec2f f = pair->flow.at<cv::Vec2f>(y, x);
      const cv::Vec2f e = pair->epipolar.at<cv::Vec2f>(y, x);
      const Eigen::Vector2d q(x + f[0], y + f[1]), ev(e[0], e[1]);
      const double near =
          DepthFromCorrespondence(m, pair->n, p, q - kSpan * ev);
      const double far = DepthFromCorrespondence(m, pair->n, p, q + kSpan * ev);
      const double depth = pair->coarse_depth.at<float>(y, x);
      if (!(near > 0 && far > 0 && depth > 0)) {
        pair->seen_o.at<uint8_t>(y, x) = 0;
        continue;
      }
      const Eigen::Vector2d fo = FlowAt(m, o, p, depth);
      const Eigen::Vector2d step =
          (FlowAt(m, o, p, far) - FlowAt(m, o, p, near)) / (2 * kSpan);
      if (!fo.allFinite() || !step.allFinite()) {
        pair->seen_o.at<uint8_t>(y, x) = 0;
        continue;
      }
      pair->flow_o.at<cv::Vec2f>(y, x) = cv::Vec2f(fo.x(), fo.y());
      pair->step_o.at<cv::Vec2f>(y, x) = cv::Vec2f(step.x(), step.y());
    }
  });
}

PairRefinement FinishRefinement(const PairData& pair,
                                const cv::Mat& residual_px) {
  DS_CHECK(residual_px.type() == CV_32F &&
           residual_px.size() == pair.flow.size());
  PairRefinement out;
  out.residual_px = residual_px.clone();
  out.residual_px.setTo(0, pair.valid == 0);
  out.flow = pair.flow.clone();
  for (int y = 0; y < out.flow.rows; ++y)
    for (int x = 0; x < out.flow.cols; ++x) {
      if (!pair.valid.at<uint8_t>(y, x)) continue;
      out.flow.at<cv::Vec2f>(y, x) +=
          out.residual_px.at<float>(y, x) * pair.epipolar.at<cv::Vec2f>(y, x);
    }
  out.depth = DepthFromFlow(pair.m, pair.n, out.flow, pair.valid);
  return out;
}

}  // namespace diffustereo
