#include "diffustereo/synth/appearance.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>

#include "diffustereo/synth/noise.h"

namespace diffustereo {

namespace {

double Smoothstep(double e0, double e1, double x) {
  const double t = std::clamp((x - e0) / (e1 - e0), 0.0, 1.0);
  return t * t * (3 - 2 * t);
}

// Anti-aliasing-friendly square wave in [0, 1] with soft edges.
double SoftSquare(double phase, double duty, double softness) {
  const double f = phase - std::floor(phase);
  return Smoothstep(0, softness, f) *
         (1 - Smoothstep(duty, duty + softness, f));
}

Eigen::Vector3d Mix(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                    double t) {
  return a + t * (b - a);
}

Eigen::Vector3d RandomDirection(Random& rng) {
  // Bands across the body, level or tilted. Directions near horizontal would
  // make planes that slice limbs lengthwise (wood-grain rings), so none.
  const double a =
      (rng.Bernoulli(0.5) ? 0.0 : rng.Uniform(-40, 40)) * M_PI / 180;
  return Eigen::Vector3d(std::sin(a), std::cos(a), 0).normalized();
}

Eigen::Vector3d RandomColor(Random& rng) {
  return HsvToRgb(rng.Uniform(0, 360), rng.Uniform(0.1, 0.85),
                  rng.Uniform(0.15, 0.9));
}

}  // namespace

const char* PatternName(Pattern pattern) {
  switch (pattern) {
    case Pattern::kPlain:
      return "plain";
    case Pattern::kStripes:
      return "stripes";
    case Pattern::kChecks:
      return "checks";
    case Pattern::kDots:
      return "dots";
    case Pattern::kPrint:
      return "print";
    case Pattern::kKnit:
      return "knit";
    case Pattern::kSkin:
      return "skin";
    case Pattern::kHair:
      return "hair";
  }
  return "?";
}

Eigen::Vector3d HsvToRgb(double h, double s, double v) {
  const double c = v * s;
  const double hp = std::fmod(h, 360.0) / 60.0;
  const double x = c * (1 - std::abs(std::fmod(hp, 2.0) - 1));
  Eigen::Vector3d rgb;
  if (hp < 1)
    rgb = {c, x, 0};
  else if (hp < 2)
    rgb = {x, c, 0};
  else if (hp < 3)
    rgb = {0, c, x};
  else if (hp < 4)
    rgb = {0, x, c};
  else if (hp < 5)
    rgb = {x, 0, c};
  else
    rgb = {c, 0, x};
  return rgb + Eigen::Vector3d::Constant(v - c);
}

Eigen::Vector3d Material::Albedo(const Eigen::Vector3d& p) const {
  const double low = 1.0 + variation * Fbm(p / 0.08, seed, 3);
  Eigen::Vector3d rgb;
  switch (pattern) {
    case Pattern::kPlain:
      // Faint fibre-scale texture only.
      rgb = color_a * (1.0 + 0.02 * GradientNoise(p / 0.003, seed + 1));
      break;
    case Pattern::kStripes: {
      const double t = SoftSquare(p.dot(direction) / period_m, 0.5, 0.08);
      rgb = Mix(color_a, color_b, t);
      break;
    }
    case Pattern::kChecks: {
      const Eigen::Vector3d other =
          direction.cross(Eigen::Vector3d(0, 0, 1)).normalized();
      const double s1 = SoftSquare(p.dot(direction) / period_m, 0.4, 0.08);
      const double s2 =
          SoftSquare((p.dot(other) + 0.3 * p.z()) / period_m, 0.4, 0.08);
      rgb = Mix(Mix(color_a, color_b, 0.6 * s1), color_c, 0.5 * s2);
      break;
    }
    case Pattern::kDots: {
      const Eigen::Vector3d q = p / period_m;
      const Eigen::Vector3d cell(std::floor(q.x()), std::floor(q.y()),
                                 std::floor(q.z()));
      const int64_t cx = static_cast<int64_t>(cell.x()),
                    cy = static_cast<int64_t>(cell.y()),
                    cz = static_cast<int64_t>(cell.z());
      const Eigen::Vector3d centre =
          cell + Eigen::Vector3d(0.3 + 0.4 * Hash01(cx, cy, cz, seed),
                                 0.3 + 0.4 * Hash01(cx, cy, cz, seed + 1),
                                 0.3 + 0.4 * Hash01(cx, cy, cz, seed + 2));
      const double r = 0.12 + 0.15 * Hash01(cx, cy, cz, seed + 3);
      const double d = (q - centre).norm();
      rgb = Mix(color_a, Hash01(cx, cy, cz, seed + 4) < 0.7 ? color_b : color_c,
                1 - Smoothstep(r - 0.03, r + 0.03, d));
      break;
    }
    case Pattern::kPrint: {
      const double n = Fbm(p / period_m, seed + 5, 4);
      rgb = color_a;
      rgb = Mix(rgb, color_b, Smoothstep(0.1, 0.16, n));
      rgb = Mix(rgb, color_c, Smoothstep(0.35, 0.41, n));
      break;
    }
    case Pattern::kKnit: {
      const Eigen::Vector3d across =
          direction.cross(Eigen::Vector3d(0, 0, 1)).normalized();
      const double u = p.dot(across) / period_m;
      const double v = p.dot(direction) / (0.8 * period_m);
      const double vee = std::abs(u - std::floor(u) - 0.5);
      const double ridge = 0.5 + 0.5 * std::cos(2 * M_PI * (v + vee));
      rgb = color_a * (0.75 + 0.35 * ridge);
      break;
    }
    case Pattern::kSkin: {
      const double blotch = Fbm(p / 0.015, seed + 6, 3);
      rgb = color_a * (1.0 + 0.06 * blotch);
      rgb = Mix(rgb, color_b,
                0.15 * Smoothstep(0.1, 0.5, Fbm(p / 0.04, seed + 7, 2)));
      break;
    }
    case Pattern::kHair: {
      // Strands run along `direction`: fine across, long along.
      const Eigen::Vector3d q = p / 0.0015;
      const Eigen::Vector3d along = direction * p.dot(direction);
      const Eigen::Vector3d scaled = (p - along) / 0.0012 + along / 0.03;
      const double strands = 0.5 + 0.5 * GradientNoise(scaled, seed + 8);
      rgb = color_a * (0.6 + 0.6 * strands) +
            0.05 * GradientNoise(q, seed + 9) * Eigen::Vector3d::Ones();
      break;
    }
  }
  return (rgb * low).cwiseMax(0.0).cwiseMin(1.0);
}

Material RandomFabric(Random& rng, bool allow_plain) {
  Material m;
  m.seed = static_cast<uint32_t>(rng.Next());
  static const Pattern kChoices[] = {Pattern::kStripes, Pattern::kChecks,
                                     Pattern::kDots, Pattern::kPrint,
                                     Pattern::kKnit};
  m.pattern = allow_plain && rng.Bernoulli(0.25) ? Pattern::kPlain
                                                 : kChoices[rng.Index(5)];
  m.color_a = RandomColor(rng);
  m.color_b = RandomColor(rng);
  m.color_c = RandomColor(rng);
  m.direction = RandomDirection(rng);
  switch (m.pattern) {
    case Pattern::kStripes:
      m.period_m = rng.Uniform(0.006, 0.06);
      break;
    case Pattern::kChecks:
      m.period_m = rng.Uniform(0.01, 0.05);
      break;
    case Pattern::kDots:
      m.period_m = rng.Uniform(0.01, 0.04);
      break;
    case Pattern::kPrint:
      m.period_m = rng.Uniform(0.02, 0.08);
      break;
    case Pattern::kKnit:
      m.period_m = rng.Uniform(0.004, 0.008);
      break;
    default:
      m.period_m = 0.02;
  }
  m.variation = rng.Uniform(0.02, 0.12);
  return m;
}

Material RandomSkin(Random& rng) {
  // Tones from light to dark, interpolated.
  static const Eigen::Vector3d kTones[] = {{0.93, 0.76, 0.65},
                                           {0.84, 0.63, 0.50},
                                           {0.68, 0.47, 0.34},
                                           {0.48, 0.32, 0.22},
                                           {0.30, 0.20, 0.14}};
  const double t = rng.Uniform(0, 4);
  const int i = std::min(3, static_cast<int>(t));
  Material m;
  m.pattern = Pattern::kSkin;
  m.seed = static_cast<uint32_t>(rng.Next());
  m.color_a = Mix(kTones[i], kTones[i + 1], t - i);
  m.color_b = Eigen::Vector3d(0.75, 0.35, 0.3).cwiseProduct(m.color_a * 1.3);
  m.variation = 0.03;
  return m;
}

Material RandomHair(Random& rng) {
  static const Eigen::Vector3d kColors[] = {
      {0.05, 0.04, 0.035}, {0.18, 0.11, 0.06}, {0.40, 0.26, 0.14},
      {0.75, 0.60, 0.38},  {0.55, 0.22, 0.10}, {0.60, 0.60, 0.60}};
  Material m;
  m.pattern = Pattern::kHair;
  m.seed = static_cast<uint32_t>(rng.Next());
  m.color_a = kColors[rng.Index(6)] * rng.Uniform(0.85, 1.15);
  m.direction = Eigen::Vector3d(0, 1, 0);
  m.variation = 0.08;
  return m;
}

Material RandomShoes(Random& rng) {
  Material m;
  m.seed = static_cast<uint32_t>(rng.Next());
  m.pattern = Pattern::kPlain;
  m.color_a = rng.Bernoulli(0.6)
                  ? HsvToRgb(rng.Uniform(0, 360), 0.2, rng.Uniform(0.05, 0.25))
                  : RandomColor(rng);
  m.variation = 0.05;
  return m;
}

}  // namespace diffustereo
