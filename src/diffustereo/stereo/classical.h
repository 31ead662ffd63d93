// Classical refinement: the coarse stage's matcher (coarse/mvs.h) on the
// pair, in a band of +- band_m around the coarse depth. Views larger than
// coarse_side_px are matched coarse to fine: in that band at coarse_side_px
// first, then at full resolution in a band of +- fine_band_m around its
// depth (around the coarse depth where it found none).
#pragma once

#include <opencv2/core.hpp>

#include "diffustereo/coarse/mvs.h"
#include "diffustereo/stereo/pair_data.h"

namespace diffustereo {

struct ClassicalOptions {
  double band_m = 0.03;
  MvsOptions matcher = StrictMatcher();
  // A 4K view searched over the whole band at full resolution takes about
  // 33 s per pair with a 96-label cost volume; the first pass has found the
  // surface to a fraction of its pixel, so full resolution only sharpens it.
  int coarse_side_px = 1024;  // longest side of the first pass
  double fine_band_m = 0.004;
  int fine_window_radius = 3;  // ZNCC window of the full-resolution pass
  void Check() const;
  // Around a good coarse surface only strong matches are worth more than
  // the coarse flow: ZNCC >= 0.8 (chosen on validation seeds 2000-2001).
  static MvsOptions StrictMatcher() {
    MvsOptions o;
    o.max_match_cost = 0.2;
    return o;
  }
};

// `matched` (optional) receives the pixels with a confident match (CV_8U);
// the rest keep the coarse flow.
PairRefinement RefineClassical(const PairData& pair,
                               const ClassicalOptions& options,
                               cv::Mat* matched = nullptr);

// A depth map at a finer size: bilinear where the four samples around a
// pixel have depth and lie within `max_step_m` of each other, else the
// nearest sample (so that no depth is made across an edge); 0 = none.
cv::Mat UpsampleDepth(const cv::Mat& depth_m, cv::Size size, double max_step_m);

}  // namespace diffustereo
