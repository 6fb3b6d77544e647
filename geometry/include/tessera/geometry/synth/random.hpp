// Deterministic randomness for the synthetic AOI generator.
//
// Everything synthetic is a pure function of a seed: the same seed gives the
// same scene, cameras and images on every platform and for any tile size or
// thread count. Two tools:
//  * Rng: a sequential generator (std::mt19937_64, whose output sequence the
//    C++ standard fixes) with uniform/normal draws written here, because the
//    std:: distributions are implementation-defined;
//  * hash_uniform(): a counter-based draw, a pure function of (seed, integer
//    coordinates), for noise evaluated per pixel or per grid node in any order.
#pragma once

#include <cmath>
#include <cstdint>
#include <numbers>
#include <random>

namespace tessera::geometry::synth {

// SplitMix64 finalizer: a bijective 64-bit mix with good avalanche.
constexpr std::uint64_t mix64(std::uint64_t z) {
  z += 0x9e3779b97f4a7c15ULL;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

// A hash of a seed and up to three integer coordinates.
constexpr std::uint64_t hash_coords(std::uint64_t seed, std::int64_t a, std::int64_t b = 0, std::int64_t c = 0) {
  std::uint64_t h = mix64(seed);
  h = mix64(h ^ static_cast<std::uint64_t>(a));
  h = mix64(h ^ static_cast<std::uint64_t>(b));
  h = mix64(h ^ static_cast<std::uint64_t>(c));
  return h;
}

// Uniform in [0, 1) from a 64-bit word (53 significant bits).
constexpr double to_unit(std::uint64_t bits) { return static_cast<double>(bits >> 11) * 0x1.0p-53; }

constexpr double hash_uniform(std::uint64_t seed, std::int64_t a, std::int64_t b = 0, std::int64_t c = 0) {
  return to_unit(hash_coords(seed, a, b, c));
}

class Rng {
 public:
  explicit Rng(std::uint64_t seed) : engine_(mix64(seed)) {}
  double uniform() { return to_unit(engine_()); }
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  // An integer in [lo, hi].
  std::int64_t integer(std::int64_t lo, std::int64_t hi) {
    return lo + static_cast<std::int64_t>(uniform() * static_cast<double>(hi - lo + 1));
  }
  bool chance(double p) { return uniform() < p; }
  // Standard normal (Box-Muller; one value per call, the pair's twin is dropped).
  double normal() {
    const double u1 = 1.0 - uniform();  // (0, 1]
    const double u2 = uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
  }
  double normal(double mean, double sigma) { return mean + sigma * normal(); }

 private:
  std::mt19937_64 engine_;
};

}  // namespace tessera::geometry::synth
