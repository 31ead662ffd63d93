// MakeHuman's macro values (sex, ethnic mix, muscle, weight, height), the
// body's shape parameters, and the morph-target weights they give.
#pragma once

#include <map>
#include <string>

namespace diffustereo {

struct BodyMacros {
  double male = 0.5;  // 0 = female, 1 = male
  // Ethnic mix, as proportions (normalised to sum 1).
  double african = 1.0 / 3, asian = 1.0 / 3, caucasian = 1.0 / 3;
  double muscle = 0.5, weight = 0.5, height = 0.5;  // each within [0, 1]
  void Check() const;  // throws Error when a value is outside [0, 1]
};

// Weights of the targets in data/makehuman/targets for `macros`: the ethnic
// targets by sex and mix, the muscle/weight corners and the height targets
// interpolated from 0.5 (no offset) to 0 and 1 (the min and max targets).
std::map<std::string, double> MacroTargetWeights(const BodyMacros& macros);

}  // namespace diffustereo
