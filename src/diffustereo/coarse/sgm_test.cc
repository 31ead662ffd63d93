#include "diffustereo/coarse/sgm.h"

#include <gtest/gtest.h>

#include <random>

#include "diffustereo/util/error.h"

namespace diffustereo {
namespace {

// Costs |k - truth| / K plus uniform noise: too noisy for a per-pixel
// winner, easy for aggregation.
CostVolume NoisyVolume(const cv::Mat& truth, int K, double noise,
                       uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0, static_cast<float>(noise));
  CostVolume v{truth.rows, truth.cols, K, {}};
  v.cost.resize(static_cast<size_t>(truth.total()) * K);
  for (int y = 0; y < truth.rows; ++y)
    for (int x = 0; x < truth.cols; ++x)
      for (int k = 0; k < K; ++k)
        v.At(y, x)[k] = std::abs(k - truth.at<float>(y, x)) / K + u(rng);
  return v;
}

// Share of pixels within one label of the truth.
double ShareCorrect(const cv::Mat& label, const cv::Mat& truth) {
  int ok = 0;
  for (int y = 0; y < truth.rows; ++y)
    for (int x = 0; x < truth.cols; ++x)
      ok += std::abs(label.at<float>(y, x) - truth.at<float>(y, x)) < 1;
  return static_cast<double>(ok) / truth.total();
}

TEST(Sgm, AggregationRecoversAPiecewiseConstantFieldThatWtaMisses) {
  // Two fronto-parallel regions (labels 4 and 11) with a jump at x = 20.
  cv::Mat truth(24, 40, CV_32F, cv::Scalar(4));
  truth(cv::Rect(20, 0, 20, 24)).setTo(11);
  const CostVolume v = NoisyVolume(truth, 16, 0.4, 3);
  const cv::Mat valid(truth.size(), CV_8U, cv::Scalar(255));
  const cv::Mat guide(truth.size(), CV_32F, cv::Scalar(0.5));
  const double raw = ShareCorrect(WinnerTakeAll(v, valid), truth);
  for (int paths : {4, 8}) {
    SgmOptions o;
    o.paths = paths;
    o.p1 = 0.2f;
    o.p2 = 1.0f;
    const cv::Mat label =
        WinnerTakeAll(AggregateSgm(v, valid, guide, o), valid);
    EXPECT_LT(raw, 0.7);
    EXPECT_GT(ShareCorrect(label, truth), 0.93) << paths << " paths";
  }
}

TEST(Sgm, ParabolaGivesSubLabelMinimum) {
  CostVolume v{1, 1, 10, std::vector<float>(10)};
  for (int k = 0; k < 10; ++k) v.cost[k] = (k - 4.3f) * (k - 4.3f);
  const cv::Mat valid(1, 1, CV_8U, cv::Scalar(255));
  EXPECT_NEAR(WinnerTakeAll(v, valid).at<float>(0, 0), 4.3, 1e-4);
}

TEST(Sgm, InvalidPixelsAreSkippedAndCutPaths) {
  // Column 5 is invalid: the left half's strong evidence must not reach the
  // right half, which decides by its own costs.
  cv::Mat truth(8, 11, CV_32F, cv::Scalar(2));
  truth(cv::Rect(6, 0, 5, 8)).setTo(7);
  CostVolume v = NoisyVolume(truth, 10, 0.0, 1);
  cv::Mat valid(truth.size(), CV_8U, cv::Scalar(255));
  valid.col(5).setTo(0);
  const cv::Mat guide(truth.size(), CV_32F, cv::Scalar(0.5));
  SgmOptions o;
  o.paths = 4;       // horizontal and vertical only: column 5 cuts every path
  o.p1 = o.p2 = 10;  // any change costs more than all the data
  const cv::Mat label = WinnerTakeAll(AggregateSgm(v, valid, guide, o), valid);
  EXPECT_EQ(label.at<float>(3, 5), -1);
  EXPECT_NEAR(label.at<float>(3, 2), 2, 1e-3);
  EXPECT_NEAR(label.at<float>(3, 8), 7, 1e-3);
}

TEST(Sgm, BadOptionsAreRefused) {
  SgmOptions o;
  o.paths = 6;
  EXPECT_THROW(o.Check(), Error);
  o.paths = 8;
  o.p2 = o.p1 / 2;
  EXPECT_THROW(o.Check(), Error);
}

}  // namespace
}  // namespace diffustereo
