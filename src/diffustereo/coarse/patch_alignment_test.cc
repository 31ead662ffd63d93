#include "diffustereo/coarse/patch_alignment.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>

#include "diffustereo/util/error.h"

namespace diffustereo {
namespace {

// A smooth texture (sinusoids of 7-19 px periods in several directions).
double Texture(double x, double y) {
  return 128 + 40 * std::sin(0.33 * x + 0.11 * y) +
         30 * std::sin(-0.17 * x + 0.41 * y + 1.0) +
         25 * std::sin(0.52 * x - 0.29 * y + 2.0) +
         15 * std::sin(0.07 * x + 0.61 * y + 0.5);
}

// `to` shows `from`'s texture through the affine map pixel_to = M pixel_from
// + m, with gain and bias: to(M p + m) = gain from(p) + bias.
struct Pair {
  cv::Mat from, to;
  Eigen::Matrix2d M;
  Eigen::Vector2d m;
};

Pair MakePair(double gain = 1, double bias = 0, int size = 96) {
  Pair p;
  p.M << 1.04, 0.03, -0.02, 0.95;
  p.m << 2.6, -1.7;
  p.from.create(size, size, CV_8UC1);
  p.to.create(size, size, CV_8UC1);
  const Eigen::Matrix2d inverse = p.M.inverse();
  for (int y = 0; y < size; ++y)
    for (int x = 0; x < size; ++x) {
      p.from.at<uint8_t>(y, x) = cv::saturate_cast<uint8_t>(Texture(x, y));
      const Eigen::Vector2d q = inverse * (Eigen::Vector2d(x, y) - p.m);
      p.to.at<uint8_t>(y, x) =
          cv::saturate_cast<uint8_t>(gain * Texture(q.x(), q.y()) + bias);
    }
  return p;
}

Eigen::Vector2d Truth(const Pair& p, const Eigen::Vector2i& c) {
  return p.M * c.cast<double>() + p.m;
}

TEST(PatchAlignment, RecoversAKnownAffineWarpFromAnOffStart) {
  const Pair p = MakePair();
  const Eigen::Vector2i c(48, 44);
  // Off by 1.4 px and with the identity instead of the true linear part.
  const Eigen::Vector2d start = Truth(p, c) + Eigen::Vector2d(1.1, -0.9);
  const PatchAlignment r =
      AlignPatch(p.from, c, p.to, start, Eigen::Matrix2d::Identity());
  ASSERT_TRUE(r.ok);
  EXPECT_TRUE(r.converged);
  // Measured 0.012 px and 0.006 (8-bit quantisation of both images);
  // bounds 0.03 and 0.015. The other tests measured 0.007 and 0.009 px.
  EXPECT_LT((r.pixel - Truth(p, c)).norm(), 0.03);
  EXPECT_LT((r.jacobian - p.M).cwiseAbs().maxCoeff(), 0.015);
  EXPECT_GT(r.correlation, 0.999);
  EXPECT_LT(r.iterations, 30);
}

TEST(PatchAlignment, IgnoresGainAndBias) {
  const Pair p = MakePair(0.6, 45);
  const Eigen::Vector2i c(40, 50);
  const PatchAlignment r = AlignPatch(
      p.from, c, p.to, Truth(p, c) + Eigen::Vector2d(-0.8, 0.7), p.M);
  ASSERT_TRUE(r.ok);
  EXPECT_LT((r.pixel - Truth(p, c)).norm(), 0.03);
  EXPECT_GT(r.correlation, 0.999);
}

TEST(PatchAlignment, AStartOnTheTruthStaysThere) {
  const Pair p = MakePair();
  const Eigen::Vector2i c(50, 50);
  PatchAlignmentOptions options;
  options.half_size = 4;
  const PatchAlignment r =
      AlignPatch(p.from, c, p.to, Truth(p, c), p.M, options);
  ASSERT_TRUE(r.ok);
  EXPECT_LT((r.pixel - Truth(p, c)).norm(), 0.03);
}

TEST(PatchAlignment, FlatOrStripedPatchesAreRefused) {
  cv::Mat flat(64, 64, CV_8UC1, cv::Scalar(90));
  EXPECT_FALSE(
      AlignPatch(flat, {32, 32}, flat, {32, 32}, Eigen::Matrix2d::Identity())
          .ok);
  // Vertical stripes: nothing fixes the warp along them.
  cv::Mat stripes(64, 64, CV_8UC1);
  for (int y = 0; y < 64; ++y)
    for (int x = 0; x < 64; ++x)
      stripes.at<uint8_t>(y, x) =
          cv::saturate_cast<uint8_t>(128 + 60 * std::sin(0.5 * x));
  EXPECT_FALSE(AlignPatch(stripes, {32, 32}, stripes, {32.3, 32},
                          Eigen::Matrix2d::Identity())
                   .ok);
}

TEST(PatchAlignment, PatchesOrWarpsOutsideTheImagesFail) {
  const Pair p = MakePair();
  // The patch and its gradient ring must lie inside `from`: 7 + 1 pixels.
  EXPECT_FALSE(
      AlignPatch(p.from, {7, 40}, p.to, {10, 40}, Eigen::Matrix2d::Identity())
          .ok);
  EXPECT_TRUE(AlignPatch(p.from, {8, 40}, p.to, Truth(p, {8, 40}), p.M).ok);
  // A start whose samples leave `to`.
  EXPECT_FALSE(
      AlignPatch(p.from, {48, 48}, p.to, {3, 48}, Eigen::Matrix2d::Identity())
          .ok);
  EXPECT_FALSE(
      AlignPatch(p.from, {48, 48}, p.to, {NAN, 48}, Eigen::Matrix2d::Identity())
          .ok);
}

// `to` through a curved map (what a surface's relief does within a patch):
// to(x) = texture(G(x)), G(x) = M^-1 (x - m) + kappa ((x - x0)^2, 0).
struct CurvedPair {
  cv::Mat from, to;
  Eigen::Matrix2d inverse;
  Eigen::Vector2d m;
  double kappa = 0.012, x0 = 48;
  Eigen::Vector2d G(const Eigen::Vector2d& x) const {
    return inverse * (x - m) +
           Eigen::Vector2d(kappa * (x.x() - x0) * (x.x() - x0), 0);
  }
  // Where `from`'s pixel p lands in `to`: G(x) = p by Newton steps.
  Eigen::Vector2d Land(const Eigen::Vector2d& p) const {
    Eigen::Vector2d x = inverse.inverse() * p + m;
    for (int it = 0; it < 20; ++it) {
      Eigen::Matrix2d J = inverse;
      J(0, 0) += 2 * kappa * (x.x() - x0);
      x -= J.inverse() * (G(x) - p);
    }
    return x;
  }
};

CurvedPair MakeCurvedPair(int size = 96) {
  CurvedPair p;
  Eigen::Matrix2d M;
  M << 1.04, 0.03, -0.02, 0.95;
  p.inverse = M.inverse();
  p.m << 2.6, -1.7;
  p.from.create(size, size, CV_8UC1);
  p.to.create(size, size, CV_8UC1);
  for (int y = 0; y < size; ++y)
    for (int x = 0; x < size; ++x) {
      p.from.at<uint8_t>(y, x) = cv::saturate_cast<uint8_t>(Texture(x, y));
      const Eigen::Vector2d q = p.G(Eigen::Vector2d(x, y));
      p.to.at<uint8_t>(y, x) =
          cv::saturate_cast<uint8_t>(Texture(q.x(), q.y()));
    }
  return p;
}

TEST(PatchAlignment, PredictedPixelsCarryReliefThatAnAffineWarpMisses) {
  const CurvedPair p = MakeCurvedPair();
  const Eigen::Vector2i c(46, 48);
  const Eigen::Vector2d truth = p.Land(c.cast<double>());
  const int h = PatchAlignmentOptions().half_size;
  // Every pixel's true landing, all shifted by what a camera's error does.
  const Eigen::Vector2d offset(0.9, -0.7);
  std::vector<Eigen::Vector2d> predicted;
  for (int v = -h; v <= h; ++v)
    for (int u = -h; u <= h; ++u)
      predicted.push_back(p.Land(Eigen::Vector2d(c.x() + u, c.y() + v)) +
                          offset);
  const PatchAlignment r = AlignPatchPredicted(p.from, c, p.to, predicted);
  ASSERT_TRUE(r.ok);
  EXPECT_TRUE(r.converged);
  const double error = (r.pixel - truth).norm();
  // Measured 0.013 px; bound 0.03.
  EXPECT_LT(error, 0.03);
  EXPECT_GT(r.correlation, 0.999);
  // The affine warp from the same start fits the curve on average, its
  // centre off by the curvature's mean over the patch (measured 0.27 px).
  const Eigen::Vector2d dx = (predicted[h * (2 * h + 1) + h + 1] -
                              predicted[h * (2 * h + 1) + h - 1]) /
                             2;
  const Eigen::Vector2d dy = (predicted[(h + 1) * (2 * h + 1) + h] -
                              predicted[(h - 1) * (2 * h + 1) + h]) /
                             2;
  Eigen::Matrix2d J;
  J << dx, dy;
  const PatchAlignment affine = AlignPatch(p.from, c, p.to, truth + offset, J);
  ASSERT_TRUE(affine.ok);
  EXPECT_GT((affine.pixel - truth).norm(), 5 * error);
}

TEST(PatchAlignment, PredictedPixelsOutsideOrFlatFail) {
  const Pair p = MakePair();
  const int h = 7, n = (2 * h + 1) * (2 * h + 1);
  std::vector<Eigen::Vector2d> predicted;
  for (int v = -h; v <= h; ++v)
    for (int u = -h; u <= h; ++u)
      predicted.push_back(Truth(p, Eigen::Vector2i(48 + u, 48 + v)));
  EXPECT_TRUE(AlignPatchPredicted(p.from, {48, 48}, p.to, predicted).ok);
  std::vector<Eigen::Vector2d> off = predicted;
  for (Eigen::Vector2d& q : off) q.x() -= 50;  // some samples leave `to`
  EXPECT_FALSE(AlignPatchPredicted(p.from, {48, 48}, p.to, off).ok);
  off = predicted;
  off[n / 2].y() = NAN;
  EXPECT_FALSE(AlignPatchPredicted(p.from, {48, 48}, p.to, off).ok);
  cv::Mat flat(96, 96, CV_8UC1, cv::Scalar(90));
  EXPECT_FALSE(AlignPatchPredicted(flat, {48, 48}, p.to, predicted).ok);
  EXPECT_THROW(AlignPatchPredicted(p.from, {48, 48}, p.to,
                                   std::vector<Eigen::Vector2d>(n - 1)),
               InternalError);
}

TEST(PatchAlignment, OptionsAreChecked) {
  PatchAlignmentOptions options;
  options.Check();
  options.half_size = 0;
  EXPECT_THROW(options.Check(), Error);
  options = {};
  options.max_iterations = 0;
  EXPECT_THROW(options.Check(), Error);
  options = {};
  options.min_step_px = 0;
  EXPECT_THROW(options.Check(), Error);
}

}  // namespace
}  // namespace diffustereo
