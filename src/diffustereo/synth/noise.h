// Procedural noise for geometry (cloth folds) and solid textures.
#pragma once

#include <Eigen/Core>
#include <cstdint>

namespace diffustereo {

// Gradient (Perlin-style) noise in [-1, 1] approximately, period-free,
// decorrelated by `seed`.
double GradientNoise(const Eigen::Vector3d& p, uint32_t seed);
// Sum of `octaves` gradient noises, each at twice the frequency and
// `gain` times the amplitude of the previous; normalised to roughly [-1, 1].
double Fbm(const Eigen::Vector3d& p, uint32_t seed, int octaves,
           double gain = 0.5);
// Hash of integers to [0, 1).
double Hash01(int64_t x, int64_t y, int64_t z, uint32_t seed);

}  // namespace diffustereo
