#include "diffustereo/geometry/image_sampling.h"

#include <gtest/gtest.h>

#include <vector>

namespace diffustereo {
namespace {

TEST(ImageSampling, BilinearIsExactOnAPlaneAndRefusesOutside) {
  cv::Mat image(5, 7, CV_32F);
  for (int y = 0; y < image.rows; ++y)
    for (int x = 0; x < image.cols; ++x) image.at<float>(y, x) = 2 * x + 3 * y;
  double v = -1;
  for (const auto& [x, y] : std::vector<std::pair<double, double>>{
           {0, 0}, {2.25, 1.5}, {6, 4}, {5.9, 3.99}, {6, 0.5}}) {
    ASSERT_TRUE(SampleBilinear(image, x, y, &v)) << x << ", " << y;
    EXPECT_NEAR(v, 2 * x + 3 * y, 1e-5) << x << ", " << y;
  }
  v = -1;
  EXPECT_FALSE(SampleBilinear(image, -0.01, 2, &v));
  EXPECT_FALSE(SampleBilinear(image, 6.01, 2, &v));
  EXPECT_FALSE(SampleBilinear(image, 3, 4.5, &v));
  EXPECT_EQ(v, -1);
  // One row or column: sampling along it still works.
  const cv::Mat row = image.row(2).clone();
  ASSERT_TRUE(SampleBilinear(row, 1.5, 0, &v));
  EXPECT_NEAR(v, 2 * 1.5 + 6, 1e-5);
}

TEST(ImageSampling, GreyOfColourAndOfGrey) {
  const cv::Mat white(2, 2, CV_8UC3, cv::Scalar(255, 255, 255));
  EXPECT_FLOAT_EQ(Gray01(white).at<float>(1, 1), 1.0f);
  const cv::Mat grey(2, 2, CV_8U, cv::Scalar(51));
  const cv::Mat g = Gray01(grey);
  EXPECT_EQ(g.type(), CV_32F);
  EXPECT_FLOAT_EQ(g.at<float>(0, 1), 0.2f);
}

TEST(ImageSampling, ZnccIgnoresGainAndOffsetAndSeesInversion) {
  const std::vector<double> a = {0.1, 0.5, 0.2, 0.9, 0.4};
  auto zncc = [&](double gain, double offset) {
    double sa = 0, sb = 0, saa = 0, sbb = 0, sab = 0;
    for (double x : a) {
      const double y = gain * x + offset;
      sa += x, sb += y, saa += x * x, sbb += y * y, sab += x * y;
    }
    const double n = a.size();
    return ZnccFromMoments(sa / n, sb / n, saa / n - sa * sa / (n * n),
                           sbb / n - sb * sb / (n * n), sab / n);
  };
  EXPECT_NEAR(zncc(3, 0.2), 1.0, 1e-12);
  EXPECT_NEAR(zncc(-0.5, 1), -1.0, 1e-12);
  // A flat window with epsilon: 0, not NaN.
  EXPECT_EQ(ZnccFromMoments(0.5, 0.5, 0.0, 0.0, 0.25, 1e-8), 0.0);
}

}  // namespace
}  // namespace diffustereo
