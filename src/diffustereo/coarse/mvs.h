// Multi-view depth matching for the coarse stage. Per view, a search along
// each pixel's ray inside a depth band (what the visual hull allows, or a
// band around a given coarse depth): ZNCC against the ring neighbours, the
// best of them (a point occluded in one neighbour is seen by the other),
// semi-global aggregation, a parabola for sub-label depth, then a geometric
// check: a depth is kept only where a neighbour's own depth agrees.
//
// Labels are depth offsets from the band's near side, so the matching
// window follows the slant of the coarse surface, not fronto-parallel planes.
#pragma once

#include <functional>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "diffustereo/coarse/sgm.h"
#include "diffustereo/geometry/mesh.h"
#include "diffustereo/geometry/rig.h"

namespace diffustereo {

struct MvsOptions {
  // Matching resolution / image resolution; 0 = full resolution up to a
  // longest side of 1024 px. Fine fabric texture (knit, 2-3 px periods at
  // 1024^2) vanishes at half resolution.
  double scale = 0;
  // Times the scale above (or the automatic one): the coarse stage tests
  // the rig on matches at 0.5.
  double relative_scale = 1;
  int window_radius = 3;  // ZNCC window (2 r + 1)^2 pixels, matching scale
  // Depth step per label: the epipolar motion it causes in the nearest
  // neighbour, in pixels of the matching resolution.
  double label_step_px = 0.75;
  int max_labels = 96;  // a longer band gets a coarser step
  // Band from a hull: from this far in front of its surface to its exit
  // along the ray (a phantom volume can be many centimetres deep), at most
  // max_band_m behind the surface.
  double front_margin_m = 0.006;
  double max_band_m = 0.25;
  // Standard deviation of a window around its plane fit (intensity in
  // [0, 1]; shading is a ramp, not texture) below which it carries no
  // evidence (0.003: below 1 grey level of sensor noise, which the
  // consistency check has to reject; higher loses dark fabric).
  double min_texture = 0.003;
  double max_match_cost = 0.6;  // 1 - ZNCC at the winner above: rejected
  SgmOptions sgm;
  // Connected regions of depth (neighbours within speckle_range_m) smaller
  // than speckle_px pixels are dropped; 0 keeps them. Small: slanted and
  // grazing surfaces (inner thighs, arms beside the torso) break into small
  // regions, and the consistency check rejects stray matches anyway (200
  // px: validation Chamfer 2.89 mm, 50 px: 2.38 mm).
  int speckle_px = 50;
  double speckle_range_m = 0.008;
  int neighbours = 1;  // ring neighbours per side matched against
  // Geometric consistency: the depth of a neighbour (up to
  // consistency_neighbours per side) at the reprojection agrees within
  // consistency_m in at least consistency_views of them.
  double consistency_m = 0.004;
  int consistency_neighbours = 2;
  int consistency_views = 1;
  int num_threads = 0;
  void Check() const;
};

// The matching resolution of `camera` / its image resolution.
double MatchingScale(const Camera& camera, const MvsOptions& options);

struct MvsStats {
  double band_s = 0, match_s = 0, check_s = 0;
  int64_t pixels = 0;      // pixels searched
  int64_t matched = 0;     // with a confident match
  int64_t consistent = 0;  // ... that a neighbour confirms
};

// Why a pixel has or has no depth (the status maps).
enum class MatchStatus : uint8_t {
  kNoSearch = 0,      // outside the band (not the person)
  kPlain = 1,         // no texture in the window
  kBandEnd = 2,       // best depth at the band's end: outside it?
  kPoorMatch = 3,     // best 1 - ZNCC above max_match_cost
  kSpeckle = 4,       // a small island unlike its surroundings
  kInconsistent = 5,  // no neighbour's depth agrees
  kConsistent = 6,    // kept
};

// CV_8U, 255 where a status map (CV_8U MatchStatus) says the matcher
// searched but kept no consistent depth, at `size` (nearest neighbour).
cv::Mat UnmatchedMask(const cv::Mat& status, cv::Size size);

// Per view of the (undistorted) rig, at the matching resolution.
struct MvsResult {
  std::vector<Camera> cameras;       // ScaledCamera of each view
  std::vector<cv::Mat> images;       // BGR8, resized
  std::vector<cv::Mat> depth_m;      // CV_32F, consistent depth, 0 = none
  std::vector<cv::Mat> raw_depth_m;  // CV_32F, confident before the check
  std::vector<cv::Mat> status;       // CV_8U, MatchStatus per pixel
  MvsStats stats;
};

// Depth bands of a closed coarse mesh (a visual hull) for `cameras`: near =
// first surface - front_margin_m, far = the last exit along the ray but at
// most max_band_m behind the first surface. CV_32F, 0 = no search.
void HullBands(const std::vector<Camera>& cameras, const TriangleMesh& hull,
               const MvsOptions& options, std::vector<cv::Mat>* near_m,
               std::vector<cv::Mat>* far_m);

// Bands of +-`half_width_m` around coarse depth maps (CV_32F, 0 = none).
void DepthBands(const std::vector<cv::Mat>& depth_m, double half_width_m,
                std::vector<cv::Mat>* near_m, std::vector<cv::Mat>* far_m);

// The matcher on one view `m` against `neighbours` (cameras and BGR8
// images at full size; options.scale is ignored: full resolution), in the
// band near_m..far_m (CV_32F at m's size, 0 = no search). Confident depth
// (CV_32F, 0 = none) before any consistency check; `status` (optional)
// receives the MatchStatus of every pixel.
cv::Mat MatchView(const Camera& m, const cv::Mat& image_m,
                  const std::vector<Camera>& neighbours,
                  const std::vector<cv::Mat>& neighbour_images,
                  const cv::Mat& near_m, const cv::Mat& far_m,
                  const MvsOptions& options, cv::Mat* status = nullptr);

// Matches every view of `rig` (undistorted; `images` BGR8 at full size).
// `band` is called with the scaled cameras and fills near/far maps at
// their size.
using BandFunction = std::function<void(
    const std::vector<Camera>&, std::vector<cv::Mat>*, std::vector<cv::Mat>*)>;
MvsResult MatchViews(
    const Rig& rig, const std::vector<cv::Mat>& images,
    const BandFunction& band, const MvsOptions& options,
    const std::function<void(const std::string&)>& progress = {});

}  // namespace diffustereo
