// Classical refinement: the coarse stage's matcher (coarse/mvs.h) on the
// pair, in a band of +- band_m around the coarse depth.
#pragma once

#include <opencv2/core.hpp>

#include "diffustereo/coarse/mvs.h"
#include "diffustereo/stereo/pair_data.h"

namespace diffustereo {

struct ClassicalOptions {
  double band_m = 0.03;
  MvsOptions matcher = StrictMatcher();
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

}  // namespace diffustereo
