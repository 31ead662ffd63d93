// The paper's diffusion kernel (Shao et al., ECCV 2022, Sec. 3), torch-free:
//   q(y_t | y_{t-1}) = N(y_{t-1} - alpha_t y_0, alpha_t I),
//   gamma_t = sum_{i<=t} alpha_i, gamma_T = 1,
//   q(y_t | y_0) = N((1 - gamma_t) y_0, gamma_t I),
// so y_T is pure noise around the coarse estimate (y = 0) and y_0 is the
// normalised ground-truth residual. Reverse steps t -> s (s < t) use the
// exact posterior q(y_s | y_t, y_0) with the network's estimate of y_0.
#pragma once

#include <vector>

namespace diffustereo {

struct DiffusionSchedule {
  int T = 30;
  std::vector<double> gamma;  // T + 1 values, gamma[0] = 0, gamma[T] = 1

  // gamma_t = (t / T)^2: fine steps near t = 0, where the last sub-pixel
  // corrections happen.
  static DiffusionSchedule Quadratic(int T);

  double Alpha(int t) const { return gamma[t] - gamma[t - 1]; }

  // Forward marginal of y_t given y_0.
  double MarginalMean(int t, double y0) const { return (1 - gamma[t]) * y0; }
  double MarginalVariance(int t) const { return gamma[t]; }

  // Posterior of y_s given y_t and y_0 (s < t): mean = a y0 + b yt.
  struct Step {
    double coef_y0 = 0, coef_yt = 0, variance = 0;
  };
  Step Posterior(int t, int s) const;

  // Timesteps visited by a sampler with `steps` steps: T = t_0 > t_1 > ... >
  // t_steps = 0, as evenly spaced as the integers allow.
  std::vector<int> StepSequence(int steps) const;

  void Check() const;  // throws Error if not increasing from 0 to 1
};

}  // namespace diffustereo
