#include "diffustereo/stereo/schedule.h"

#include <cmath>

#include "diffustereo/util/error.h"

namespace diffustereo {

DiffusionSchedule DiffusionSchedule::Quadratic(int T) {
  if (T < 1 || T > 1000) Fail("diffusion: T must be within 1..1000, got {}", T);
  DiffusionSchedule s;
  s.T = T;
  s.gamma.resize(T + 1);
  for (int t = 0; t <= T; ++t)
    s.gamma[t] = std::pow(static_cast<double>(t) / T, 2);
  return s;
}

DiffusionSchedule::Step DiffusionSchedule::Posterior(int t, int s) const {
  DS_CHECK(0 <= s && s < t && t <= T);
  const double gt = gamma[t], gs = gamma[s];
  Step step;
  step.coef_y0 = (gt - gs) / gt;
  step.coef_yt = gs / gt;
  step.variance = (gt - gs) * gs / gt;
  return step;
}

std::vector<int> DiffusionSchedule::StepSequence(int steps) const {
  if (steps < 1 || steps > T)
    Fail("diffusion: steps must be within 1..{}, got {}", T, steps);
  std::vector<int> seq;
  for (int i = 0; i <= steps; ++i)
    seq.push_back(static_cast<int>(
        std::lround(T * (1.0 - static_cast<double>(i) / steps))));
  return seq;
}

void DiffusionSchedule::Check() const {
  if (static_cast<int>(gamma.size()) != T + 1 || gamma[0] != 0 ||
      std::abs(gamma[T] - 1) > 1e-12)
    Fail("diffusion schedule: gamma must run from 0 to 1 over T + 1 values");
  for (int t = 1; t <= T; ++t)
    if (!(gamma[t] > gamma[t - 1]))
      Fail("diffusion schedule: gamma must increase (t = {})", t);
}

}  // namespace diffustereo
