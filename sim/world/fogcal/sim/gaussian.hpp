#pragma once
// The simulator's random numbers: xoshiro256++ (Blackman & Vigna 2019) seeded through splitmix64,
// with uniform and standard normal draws. The normal is Marsaglia & Tsang's ziggurat (2000) with
// 256 layers, exact: rectangle test, exact wedge test against exp(−x²/2), Marsaglia's (1964)
// exact tail beyond r. One 64-bit word gives the layer (8 bits), the sign (1 bit) and a 52-bit
// uniform, so ≈ 98.5 % of draws cost one generator step, one multiply and one compare.
// The streams are fixed by this file alone (no std:: distributions, whose algorithms differ
// between standard libraries): a seed gives the same numbers on every platform.
// See docs/architecture.md (sim/world) and tests/gaussian_test.cpp.

#include <array>
#include <bit>
#include <cstdint>
#include <limits>

namespace fogcal::sim {

/// xoshiro256++ 1.0: period 2^256 − 1, passes BigCrush; satisfies UniformRandomBitGenerator.
class Xoshiro256pp {
 public:
  using result_type = std::uint64_t;
  explicit Xoshiro256pp(std::uint64_t seed = 1) { this->seed(seed); }
  /// The state is four successive splitmix64 outputs of `seed` (never all zero).
  void seed(std::uint64_t seed);
  static constexpr result_type min() { return 0; }
  static constexpr result_type max() { return std::numeric_limits<result_type>::max(); }
  result_type operator()() {
    const std::uint64_t result = rotl(s_[0] + s_[3], 23) + s_[0];
    const std::uint64_t t = s_[1] << 17;
    s_[2] ^= s_[0];
    s_[3] ^= s_[1];
    s_[1] ^= s_[2];
    s_[0] ^= s_[3];
    s_[2] ^= t;
    s_[3] = rotl(s_[3], 45);
    return result;
  }

 private:
  static constexpr std::uint64_t rotl(std::uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
  std::array<std::uint64_t, 4> s_{};
};

/// Layer tables of the 256-layer ziggurat for f(x) = exp(−x²/2), computed once (see gaussian.cpp).
struct ZigguratTables {
  static constexpr int kLayers = 256;
  double r = 0.0;   // start of the tail
  double v = 0.0;   // area of every layer (the base layer including the tail)
  // x[0] = v / f(r) (the base layer's virtual width), x[1] = r, ..., x[255]; x[256] = 0.
  std::array<double, kLayers + 1> x{};
  std::array<double, kLayers + 1> f{};   // f[i] = exp(−x[i]²/2); f[256] = 1
  std::array<double, kLayers> w{};       // x[i] · 2^−52: scales a 52-bit integer into layer i
  static const ZigguratTables& get();
};

/// The simulator's generator: one xoshiro256++ stream with uniform and normal draws.
class Rng {
 public:
  using result_type = std::uint64_t;
  explicit Rng(std::uint64_t seed = 1) : engine_(seed), zig_(&ZigguratTables::get()) {}
  static constexpr result_type min() { return Xoshiro256pp::min(); }
  static constexpr result_type max() { return Xoshiro256pp::max(); }
  result_type operator()() { return engine_(); }

  /// Uniform on [0, 1), 53 random bits.
  double uniform() { return static_cast<double>(static_cast<std::int64_t>(engine_() >> 11)) * 0x1.0p-53; }
  /// Uniform on [a, b).
  double uniform(double a, double b) { return a + (b - a) * uniform(); }

  /// Standard normal N(0, 1).
  double normal() {
    for (;;) {
      const std::uint64_t u = engine_();
      const int i = static_cast<int>(u & 0xFF);
      // 52 bits (12..63), independent of the layer (0..7) and sign (8) bits; via int64, which
      // converts to double in one instruction.
      const auto j = static_cast<std::int64_t>(u >> 12);
      const double x = static_cast<double>(j) * zig_->w[i];
      // The sign goes straight into the sign bit (x ≥ 0): a branch on it would be mispredicted
      // half the time.
      const std::uint64_t sign = (u & 0x100) << 55;
      if (x < zig_->x[i + 1]) return std::bit_cast<double>(std::bit_cast<std::uint64_t>(x) | sign);
      const double y = slow_path(i, x);
      if (y >= 0.0) return std::bit_cast<double>(std::bit_cast<std::uint64_t>(y) | sign);
    }
  }

 private:
  // The tail (layer 0) or the wedge test (layers 1..255); a negative result means rejected.
  double slow_path(int layer, double x);
  Xoshiro256pp engine_;
  const ZigguratTables* zig_;
};

}  // namespace fogcal::sim
