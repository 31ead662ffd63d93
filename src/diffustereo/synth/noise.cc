#include "diffustereo/synth/noise.h"

#include <cmath>

namespace diffustereo {

namespace {

inline uint32_t HashInt(int64_t x, int64_t y, int64_t z, uint32_t seed) {
  uint64_t h = static_cast<uint64_t>(x) * 0x8da6b343ull ^
               static_cast<uint64_t>(y) * 0xd8163841ull ^
               static_cast<uint64_t>(z) * 0xcb1ab31full ^
               (static_cast<uint64_t>(seed) * 0x9E3779B97F4A7C15ull);
  h ^= h >> 33;
  h *= 0xff51afd7ed558ccdull;
  h ^= h >> 33;
  h *= 0xc4ceb9fe1a85ec53ull;
  h ^= h >> 33;
  return static_cast<uint32_t>(h);
}

// One of 12 edge directions of a cube, dotted with (x, y, z).
inline double Grad(uint32_t h, double x, double y, double z) {
  switch (h % 12) {
    case 0:
      return x + y;
    case 1:
      return -x + y;
    case 2:
      return x - y;
    case 3:
      return -x - y;
    case 4:
      return x + z;
    case 5:
      return -x + z;
    case 6:
      return x - z;
    case 7:
      return -x - z;
    case 8:
      return y + z;
    case 9:
      return -y + z;
    case 10:
      return y - z;
    default:
      return -y - z;
  }
}

inline double Fade(double t) { return t * t * t * (t * (t * 6 - 15) + 10); }

}  // namespace

double Hash01(int64_t x, int64_t y, int64_t z, uint32_t seed) {
  return HashInt(x, y, z, seed) * (1.0 / 4294967296.0);
}

double GradientNoise(const Eigen::Vector3d& p, uint32_t seed) {
  const double fx = std::floor(p.x()), fy = std::floor(p.y()),
               fz = std::floor(p.z());
  const int64_t ix = static_cast<int64_t>(fx), iy = static_cast<int64_t>(fy),
                iz = static_cast<int64_t>(fz);
  const double x = p.x() - fx, y = p.y() - fy, z = p.z() - fz;
  const double u = Fade(x), v = Fade(y), w = Fade(z);
  double corner[8];
  for (int c = 0; c < 8; ++c) {
    const int dx = c & 1, dy = (c >> 1) & 1, dz = (c >> 2) & 1;
    corner[c] =
        Grad(HashInt(ix + dx, iy + dy, iz + dz, seed), x - dx, y - dy, z - dz);
  }
  const double x00 = corner[0] + u * (corner[1] - corner[0]);
  const double x10 = corner[2] + u * (corner[3] - corner[2]);
  const double x01 = corner[4] + u * (corner[5] - corner[4]);
  const double x11 = corner[6] + u * (corner[7] - corner[6]);
  const double y0 = x00 + v * (x10 - x00);
  const double y1 = x01 + v * (x11 - x01);
  return y0 + w * (y1 - y0);
}

double Fbm(const Eigen::Vector3d& p, uint32_t seed, int octaves, double gain) {
  double sum = 0, amplitude = 1, norm = 0;
  Eigen::Vector3d q = p;
  for (int o = 0; o < octaves; ++o) {
    sum += amplitude * GradientNoise(q, seed + 7919u * o);
    norm += amplitude;
    amplitude *= gain;
    q = 2.03 * q + Eigen::Vector3d(17.1, 31.7, 5.3);
  }
  return norm > 0 ? sum / norm : 0.0;
}

}  // namespace diffustereo
