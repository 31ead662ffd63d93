// Test hooks of the inference (not part of the API).
#pragma once

#include <opencv2/core.hpp>

#include "diffustereo/stereo/model.h"
#include "diffustereo/stereo/pair_data.h"

namespace diffustereo {

// One forward of the diffusion net at time t on the whole valid area
// (tile = 0) or tiled; returns the estimate of y_0 (normalised).
cv::Mat PredictY0(const StereoModel& model, const PairData& pair,
                  const cv::Mat& y_t, int t, int tile);

}  // namespace diffustereo
