// Two-view geometry of a view pair (m, n) for the stereo stage: flow from
// depth (paper Eq. 1) and back, the epipolar direction, visibility.
//
// Cameras are pinhole without distortion (images are undistorted at load).
// Flow is in pixels of view n: pixel o of m corresponds to o + flow in n.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "diffustereo/geometry/camera.h"

namespace diffustereo {

// Defaults shared by every stage that builds pair maps: the depth step that
// gives the epipolar direction, and how far two depths of one surface may
// differ for a view to see it.
inline constexpr double kEpipolarBetaM = 0.01;
inline constexpr double kVisibilityToleranceM = 0.005;

// pi_n(pi_m^-1(o, depth)) - o.
Eigen::Vector2d FlowAt(const Camera& m, const Camera& n,
                       const Eigen::Vector2d& o, double depth_m);

// Unit direction in n's image in which the flow moves as the depth grows:
// normalize(flow(depth + beta) - flow(depth)).
Eigen::Vector2d EpipolarDirectionAt(const Camera& m, const Camera& n,
                                    const Eigen::Vector2d& o, double depth_m,
                                    double beta_m);

// Camera-z depth in m of the point on o's ray that is closest to the ray of
// q in n (ray-ray triangulation; exact when q is on o's epipolar line).
// Returns 0 when the rays are parallel or the point is behind a camera.
double DepthFromCorrespondence(const Camera& m, const Camera& n,
                               const Eigen::Vector2d& o,
                               const Eigen::Vector2d& q);

// F with q^T F o = 0 for corresponding homogeneous pixels o (m), q (n).
Eigen::Matrix3d FundamentalMatrix(const Camera& m, const Camera& n);

struct PairMaps {
  cv::Mat flow;      // H x W CV_32FC2, pixels of n; 0 where invalid
  cv::Mat epipolar;  // H x W CV_32FC2, unit direction of increasing depth
  cv::Mat valid;     // H x W CV_8U, 255 where depth > 0 and both project
};

// Flow of `depth_m` (H x W CV_32F of view m, 0 = none) and the epipolar
// direction e = normalize(flow(depth + beta) - flow(depth)).
PairMaps ComputePairMaps(const Camera& m, const Camera& n,
                         const cv::Mat& depth_m,
                         double beta_m = kEpipolarBetaM);

// Inverse of the flow map: depth from flow where `valid`.
cv::Mat DepthFromFlow(const Camera& m, const Camera& n, const cv::Mat& flow,
                      const cv::Mat& valid);

// 255 where the surface point of pixel (m, depth_m) is seen by n: it
// projects inside n and n's depth there agrees within `tolerance_m`.
cv::Mat VisibilityMask(const Camera& m, const cv::Mat& depth_m, const Camera& n,
                       const cv::Mat& depth_n,
                       double tolerance_m = kVisibilityToleranceM);

// Depth of n at subpixel q: bilinear over the 4 neighbours when all have
// depth, else the nearest pixel's; 0 outside or where there is none.
double SampleDepth(const cv::Mat& depth, const Eigen::Vector2d& q);

}  // namespace diffustereo
