// Procedural solid textures for generated people: fabric patterns, skin,
// hair. Evaluated per rendered sample at a rest-pose point (metres), so the
// detail is not limited by vertex density.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>

#include "diffustereo/util/random.h"

namespace diffustereo {

enum class Pattern : uint8_t {
  kPlain,    // nearly uniform: the hard case for stereo
  kStripes,  // two colours, any direction, 5-60 mm period
  kChecks,   // plaid: two crossing stripe sets
  kDots,     // a dot per cell
  kPrint,    // thresholded noise blobs in three colours
  kKnit,     // rows of small V stitches
  kSkin,
  kHair,
};

const char* PatternName(Pattern pattern);

struct Material {
  Pattern pattern = Pattern::kPlain;
  Eigen::Vector3d color_a{0.5, 0.5, 0.5};  // linear RGB in [0, 1]
  Eigen::Vector3d color_b{0.2, 0.2, 0.2};
  Eigen::Vector3d color_c{0.8, 0.8, 0.8};
  double period_m = 0.02;              // pattern scale
  Eigen::Vector3d direction{0, 1, 0};  // stripe / knit row direction (unit)
  double variation = 0.05;             // low-frequency brightness noise
  uint32_t seed = 0;

  // Albedo at rest-pose point `p` (metres).
  Eigen::Vector3d Albedo(const Eigen::Vector3d& p) const;
};

// Random materials of each kind.
Material RandomFabric(Random& rng, bool allow_plain);
Material RandomSkin(Random& rng);
Material RandomHair(Random& rng);
Material RandomShoes(Random& rng);

// HSV (h in [0, 360), s, v in [0, 1]) to RGB.
Eigen::Vector3d HsvToRgb(double h, double s, double v);

}  // namespace diffustereo
