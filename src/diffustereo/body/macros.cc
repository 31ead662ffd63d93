#include "diffustereo/body/macros.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "diffustereo/util/error.h"

namespace diffustereo {

void BodyMacros::Check() const {
  for (double v : {male, african, asian, caucasian, muscle, weight, height})
    if (!(v >= 0 && v <= 1))
      Fail("body macros must lie within [0, 1], got {}", v);
  if (!(african + asian + caucasian > 0))
    Fail("body macros: the ethnic mix is all zero");
}

std::map<std::string, double> MacroTargetWeights(const BodyMacros& macros) {
  const double eth[3] = {macros.african, macros.asian, macros.caucasian};
  const double eth_sum = eth[0] + eth[1] + eth[2] + 1e-9;
  const char* kEthnic[3] = {"african", "asian", "caucasian"};
  const double male = macros.male;
  std::map<std::string, double> weights;
  for (int e = 0; e < 3; ++e) {
    weights[fmt::format("{}-male-young", kEthnic[e])] = male * eth[e] / eth_sum;
    weights[fmt::format("{}-female-young", kEthnic[e])] =
        (1 - male) * eth[e] / eth_sum;
  }
  // Corner weights: 0 at 0.5, rising linearly to 1 at either end.
  auto up = [](double x) { return std::max(0.0, 2 * x - 1); };
  auto down = [](double x) { return std::max(0.0, 1 - 2 * x); };
  for (const char* sex : {"male", "female"}) {
    const double s = std::string(sex) == "male" ? male : 1 - male;
    for (const char* m : {"min", "max"})
      for (const char* w : {"min", "max"}) {
        const double fm =
            std::string(m) == "max" ? up(macros.muscle) : down(macros.muscle);
        const double fw =
            std::string(w) == "max" ? up(macros.weight) : down(macros.weight);
        weights[fmt::format("universal-{}-young-{}muscle-{}weight", sex, m,
                            w)] = s * fm * fw;
      }
    weights[fmt::format("height-{}-young-maxheight", sex)] =
        s * up(macros.height);
    weights[fmt::format("height-{}-young-minheight", sex)] =
        s * down(macros.height);
  }
  return weights;
}

}  // namespace diffustereo
