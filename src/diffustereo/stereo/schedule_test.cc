#include "diffustereo/stereo/schedule.h"

#include <gtest/gtest.h>

#include <cmath>

#include "diffustereo/util/random.h"

namespace diffustereo {
namespace {

TEST(Schedule, ForwardMarginalMatchesMonteCarlo) {
  const DiffusionSchedule s = DiffusionSchedule::Quadratic(30);
  Random rng(1);
  const double y0 = 1.7;
  const int n = 200000;
  for (int check : {1, 7, 15, 30}) {
    double sum = 0, sum2 = 0;
    for (int i = 0; i < n; ++i) {
      // Run the kernel q(y_t | y_{t-1}) from y_0.
      double y = y0;
      for (int t = 1; t <= check; ++t)
        y = y - s.Alpha(t) * y0 + std::sqrt(s.Alpha(t)) * rng.Normal();
      sum += y;
      sum2 += y * y;
    }
    const double mean = sum / n, var = sum2 / n - mean * mean;
    EXPECT_NEAR(mean, s.MarginalMean(check, y0),
                4 * std::sqrt(s.gamma[check] / n) + 1e-9);
    EXPECT_NEAR(var, s.MarginalVariance(check), 0.01 * s.gamma[check] + 1e-9);
  }
}

TEST(Schedule, PosteriorMatchesMonteCarloRegression) {
  // Joint samples (y_s, y_t) given y_0: E[y_s | y_t] is linear in y_t with
  // the posterior's coefficients; the residual variance is its variance.
  const DiffusionSchedule sch = DiffusionSchedule::Quadratic(30);
  Random rng(2);
  const double y0 = -0.8;
  for (const auto& [t, s] :
       std::vector<std::pair<int, int>>{{30, 29}, {12, 11}, {30, 27}, {9, 3}}) {
    const int n = 200000;
    double sx = 0, sy = 0, sxx = 0, sxy = 0;
    std::vector<double> xs(n), ys(n);
    for (int i = 0; i < n; ++i) {
      const double ys_ =
          sch.MarginalMean(s, y0) + std::sqrt(sch.gamma[s]) * rng.Normal();
      // From s to t the kernel composes to N(y_s - (g_t - g_s) y0, g_t - g_s).
      const double yt = ys_ - (sch.gamma[t] - sch.gamma[s]) * y0 +
                        std::sqrt(sch.gamma[t] - sch.gamma[s]) * rng.Normal();
      xs[i] = yt;
      ys[i] = ys_;
      sx += yt;
      sy += ys_;
      sxx += yt * yt;
      sxy += yt * ys_;
    }
    const double slope =
        (sxy / n - sx / n * sy / n) / (sxx / n - sx / n * sx / n);
    const double intercept = sy / n - slope * sx / n;
    double rss = 0;
    for (int i = 0; i < n; ++i)
      rss += std::pow(ys[i] - intercept - slope * xs[i], 2);
    const DiffusionSchedule::Step p = sch.Posterior(t, s);
    EXPECT_NEAR(slope, p.coef_yt, 0.01) << t << "->" << s;
    EXPECT_NEAR(intercept, p.coef_y0 * y0, 0.01) << t << "->" << s;
    EXPECT_NEAR(rss / n, p.variance, 0.02 * p.variance + 1e-6)
        << t << "->" << s;
  }
}

TEST(Schedule, StrideOneIsThePlainStep) {
  const DiffusionSchedule s = DiffusionSchedule::Quadratic(30);
  for (int t = 1; t <= 30; ++t) {
    const DiffusionSchedule::Step p = s.Posterior(t, t - 1);
    // Paper: y_{t-1} = (alpha_t / gamma_t) y0 + (gamma_{t-1} / gamma_t) y_t
    // + sigma_t eps, sigma_t^2 = alpha_t gamma_{t-1} / gamma_t.
    EXPECT_DOUBLE_EQ(p.coef_y0, s.Alpha(t) / s.gamma[t]);
    EXPECT_DOUBLE_EQ(p.coef_yt, s.gamma[t - 1] / s.gamma[t]);
    EXPECT_NEAR(p.variance, s.Alpha(t) * s.gamma[t - 1] / s.gamma[t], 1e-15);
  }
  EXPECT_EQ(s.StepSequence(30).size(), 31u);
  EXPECT_EQ(s.StepSequence(10),
            (std::vector<int>{30, 27, 24, 21, 18, 15, 12, 9, 6, 3, 0}));
  EXPECT_EQ(s.StepSequence(5).back(), 0);
  // The last step is deterministic: it lands on the estimate of y_0.
  EXPECT_DOUBLE_EQ(s.Posterior(3, 0).coef_y0, 1.0);
  EXPECT_DOUBLE_EQ(s.Posterior(3, 0).variance, 0.0);
}

}  // namespace
}  // namespace diffustereo
