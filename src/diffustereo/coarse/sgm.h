// Semi-global matching (Hirschmueller, PAMI 2008): a per-pixel cost over
// discrete labels aggregated along 1-D paths, with a small penalty for a
// one-label change and a large one, reduced across image edges, for jumps.
#pragma once

#include <opencv2/core.hpp>
#include <vector>

namespace diffustereo {

struct SgmOptions {
  int paths = 8;     // 4 (horizontal, vertical) or 8 (+ diagonals)
  float p1 = 0.05f;  // one-label change, in cost units
  float p2 = 0.5f;   // larger jumps, at flat image regions
  // P2 / (1 + |I(p) - I(prev)| / edge_intensity) across an edge (intensity
  // in [0, 1]); the reduced P2 never falls below 1.5 P1.
  float edge_intensity = 0.08f;
  void Check() const;
};

// A dense cost volume over an H x W image region and K labels, stored
// pixel-major: cost[(y * W + x) * K + k].
struct CostVolume {
  int height = 0, width = 0, labels = 0;
  std::vector<float> cost;
  float* At(int y, int x) {
    return cost.data() + (static_cast<size_t>(y) * width + x) * labels;
  }
  const float* At(int y, int x) const {
    return cost.data() + (static_cast<size_t>(y) * width + x) * labels;
  }
};

// Sum over the paths of the path costs L_r (same layout as `volume`).
// `valid` (H x W CV_8U) marks the pixels that take part: paths restart after
// an invalid pixel. `guide` (H x W CV_32F, intensity in [0, 1]) adapts P2.
CostVolume AggregateSgm(const CostVolume& volume, const cv::Mat& valid,
                        const cv::Mat& guide, const SgmOptions& options);

// Per valid pixel, the label of the lowest aggregated cost refined by a
// parabola through it and its neighbours (H x W CV_32F, -1 = invalid).
cv::Mat WinnerTakeAll(const CostVolume& aggregated, const cv::Mat& valid);

}  // namespace diffustereo
