// Sub-pixel alignment of a small patch of one image in another: the affine
// warp that maximises their zero-mean normalised cross-correlation (the
// criterion of ECC, Evangelidis & Psarakis 2008), by inverse compositional
// Gauss-Newton steps (Baker & Matthews 2004) with gain and bias compensated.
// The template's gradients and Hessian are computed once, so a 15 x 15
// patch costs ~13 us, a ninth of cv::findTransformECC (whose per-call set-up
// dominates at this size), at the same accuracy (bench_coarse
// --benchmark_filter=PatchAlignment).
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <vector>

namespace diffustereo {

struct PatchAlignmentOptions {
  int half_size = 7;  // the patch is (2 half_size + 1)^2 pixels
  int max_iterations = 30;
  // Ends when the update of the warp moves no patch corner by more than this
  // (pixels of `to`).
  double min_step_px = 1e-3;
  void Check() const;
};

struct PatchAlignment {
  bool ok = false;         // inside `to`, textured, correlation >= 0
  bool converged = false;  // the last step was below min_step_px
  double correlation = 0;  // ZNCC at the final warp, in [-1, 1]
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();  // where `center` lands
  // AlignPatch's final linear part (AlignPatchPredicted: the identity).
  Eigen::Matrix2d jacobian = Eigen::Matrix2d::Identity();
  int iterations = 0;
};

// Aligns the patch of `from` around the integer pixel `center` in `to` (both
// CV_8UC1; pixel centres at integer coordinates), starting from the warp
// that sends `center` to `pixel_to` with the linear part `jacobian_to`
// (d pixel_to / d pixel_from). The patch and a one-pixel ring around it (for
// its gradients) must lie inside `from`; a warp whose samples leave `to`
// fails (ok = false).
PatchAlignment AlignPatch(const cv::Mat& from, const Eigen::Vector2i& center,
                          const cv::Mat& to, const Eigen::Vector2d& pixel_to,
                          const Eigen::Matrix2d& jacobian_to,
                          const PatchAlignmentOptions& options = {});

// The same criterion for a patch whose pixels are predicted to land at
// `predicted` in `to` (the (2 half_size + 1)^2 pixels row by row from the top
// left; e.g. through a depth map, which carries the surface's relief that an
// affine warp cannot), up to one common translation, by forward Gauss-Newton
// steps. `pixel` = the centre's prediction + that translation.
PatchAlignment AlignPatchPredicted(
    const cv::Mat& from, const Eigen::Vector2i& center, const cv::Mat& to,
    const std::vector<Eigen::Vector2d>& predicted,
    const PatchAlignmentOptions& options = {});

}  // namespace diffustereo
