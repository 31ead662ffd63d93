// Deterministic random numbers: the same seed gives the same people on every
// machine (std:: distributions are implementation-defined, so not used).
#pragma once

#include <cmath>
#include <cstdint>
#include <vector>

namespace diffustereo {

class Random {
 public:
  explicit Random(uint64_t seed) : state_(seed * 0x9E3779B97F4A7C15ull + 1) {}
  // The stream that starts from this raw splitmix64 state.
  static Random FromState(uint64_t state) {
    Random r(0);
    r.state_ = state;
    return r;
  }

  // splitmix64
  uint64_t Next() {
    uint64_t z = (state_ += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  // Uniform in [0, 1).
  double Uniform() { return (Next() >> 11) * (1.0 / 9007199254740992.0); }
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }
  // Integer in [0, n).
  int Index(int n) { return static_cast<int>(Uniform() * n); }
  bool Bernoulli(double p) { return Uniform() < p; }
  double Normal() {
    const double u1 = 1.0 - Uniform(), u2 = Uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
  }
  // A child stream, independent of later draws from this one.
  Random Fork() { return Random(Next()); }

 private:
  uint64_t state_;
};

}  // namespace diffustereo
