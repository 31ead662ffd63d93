// A view pair (m, n) with a coarse depth of m, refined along the epipolar
// direction only: the refined flow is x_c + e * r, r a scalar residual in
// pixels. What every refinement method reads, and what it returns.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>

#include "diffustereo/geometry/camera.h"
#include "diffustereo/geometry/pair_geometry.h"

namespace diffustereo {

// Everything about a view pair that refinement reads (all H x W of view m).
struct PairData {
  Camera m, n;               // undistorted
  cv::Mat image_m, image_n;  // BGR8 (image_n at n's size)
  cv::Mat coarse_depth;      // CV_32F, camera-z metres, 0 = none
  cv::Mat valid;             // CV_8U: coarse depth > 0 and the flow exists
  cv::Mat flow;              // CV_32FC2 coarse flow x_c (pixels of n)
  cv::Mat epipolar;          // CV_32FC2 unit e^m
  // CV_8U, 255 where the coarse stage found no consistent match in m (may
  // be empty: unknown). Set by the caller; costnet reads it.
  cv::Mat unmatched;
  // A third view o (AddThirdView; empty: none). Where the depth of each
  // residual r along e puts the point in o: flow_o + r step_o (pixels of o;
  // linear in r to within 0.01 px over +-12 px on a ring at 2-3 m).
  Camera o;
  cv::Mat image_o;  // BGR8 at o's size
  cv::Mat flow_o;   // CV_32FC2 coarse flow into o
  cv::Mat step_o;   // CV_32FC2 d(point in o) / d(residual px along e)
  cv::Mat seen_o;   // CV_8U 255 where the coarse surfaces say o sees it
  // Supervision, for training and evaluation (may be empty):
  cv::Mat gt_residual;  // CV_32F: (x_gt - x_c) . e, pixels
  cv::Mat gt_weight;    // CV_8U: GT visible in n and valid
  uint64_t serial = 0;  // unique per MakePairData call (cache key)
};

// Builds PairData; `gt_depth_m`/`gt_depth_n` may be empty. `mask_m` (may be
// empty) limits the valid pixels to the person.
PairData MakePairData(const Camera& m, const Camera& n, const cv::Mat& image_m,
                      const cv::Mat& image_n, const cv::Mat& mask_m,
                      const cv::Mat& coarse_depth_m, const cv::Mat& gt_depth_m,
                      const cv::Mat& gt_depth_n, double beta_m = kEpipolarBetaM,
                      double visibility_tolerance_m = kVisibilityToleranceM);

// Adds view o to `pair`: the coarse depths of m (pair->coarse_depth) and o
// (CV_32F at o's size) decide where o sees the surface.
void AddThirdView(const Camera& o, const cv::Mat& image_o,
                  const cv::Mat& coarse_depth_o, PairData* pair,
                  double visibility_tolerance_m = kVisibilityToleranceM);

// A refined pair (all H x W of view m).
struct PairRefinement {
  cv::Mat residual_px;  // CV_32F along e (0 where invalid)
  cv::Mat flow;         // CV_32FC2 refined flow
  cv::Mat depth;        // CV_32F refined depth of m (0 = none)
  // CV_32F in [0, 1] for methods that rate their pixels (costnet); empty
  // otherwise.
  cv::Mat confidence;
};

// Flow x_c + e r and its triangulated depth.
PairRefinement FinishRefinement(const PairData& pair,
                                const cv::Mat& residual_px);

}  // namespace diffustereo
