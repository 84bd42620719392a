// Tests of the simulator's generator (sim/world/fogcal/sim/gaussian.hpp): the ziggurat's tables,
// determinism per seed, and the statistics of 10^7 standard normal draws against N(0, 1).
//
// Bounds. Every statistic below is, at n = 10^7, normal to a very good approximation, with the
// standard error of its sampling distribution under the null hypothesis "the draws are i.i.d.
// N(0, 1)" (Kendall & Stuart; Cramér §27-28):
//   mean            x̄          SE √(1/n)            (Var x = 1)
//   variance        m2          SE √(2/n)            (Var (x²) = μ4 − σ⁴ = 2)
//   skewness        g1 = m3/m2^1.5   SE √(6/n)
//   excess kurtosis g2 = m4/m2² − 3  SE √(24/n)
//   lag-1 autocorrelation      SE √(1/n)
//   count beyond ±c  Binomial(n, p = erfc(c/√2)): SE √(n p (1 − p))
// Each check allows 5 SE: a correct generator fails one with probability 5.7·10^-7 (two-sided).
// The histogram's χ² has k − 1 degrees of freedom (k bins, all expected counts ≥ 70, so the χ²
// approximation holds); its bounds are the 10^-6 lower and upper quantiles by Wilson–Hilferty,
// χ²_q ≈ ν (1 − 2/(9ν) + z_q √(2/(9ν)))³ with z = ∓4.753.
// The seeds are fixed; the draws are deterministic, so each test's result is too.

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <numbers>
#include <vector>

#include "fogcal/sim/gaussian.hpp"

using fogcal::sim::Rng;
using fogcal::sim::Xoshiro256pp;
using fogcal::sim::ZigguratTables;

namespace {

constexpr int kDraws = 10'000'000;
constexpr double kZ = 5.0;

double normal_tail(double c) { return std::erfc(c / std::numbers::sqrt2); }  // P(|x| > c)
double normal_cdf(double x) { return 0.5 * std::erfc(-x / std::numbers::sqrt2); }

double chi2_quantile(double nu, double z) {  // Wilson–Hilferty
  const double a = 2.0 / (9.0 * nu);
  const double c = 1.0 - a + z * std::sqrt(a);
  return nu * c * c * c;
}

}  // namespace

TEST(Ziggurat, TablesHaveEqualLayersAndTheKnownTail) {
  const ZigguratTables& t = ZigguratTables::get();
  // Marsaglia & Tsang (2000) give r = 3.6541528853610088 and v = 0.00492867323399 for 256 layers.
  EXPECT_NEAR(t.r, 3.6541528853610088, 1e-12);
  EXPECT_NEAR(t.v, 0.00492867323399, 1e-13);
  const int n = ZigguratTables::kLayers;
  EXPECT_NEAR(t.x[0] * t.f[1], t.v, 1e-15);  // base layer (with the tail)
  for (int i = 1; i < n - 1; ++i) {
    EXPECT_NEAR(t.x[i] * (t.f[i + 1] - t.f[i]), t.v, 1e-15) << i;  // every layer has area v
    EXPECT_GT(t.x[i], t.x[i + 1]) << i;
    EXPECT_NEAR(t.f[i], std::exp(-0.5 * t.x[i] * t.x[i]), 1e-15) << i;
  }
  // The top layer closes on f(0) = 1 only as well as r can be resolved in a double: the
  // recurrence amplifies r's last bit ~10^3-fold. 1e-12 relative is a probability error of
  // ~10^-14 per draw, far below anything 10^7 draws can see.
  EXPECT_NEAR(t.x[n - 1] * (1.0 - t.f[n - 1]) / t.v, 1.0, 1e-12);
  for (int i = 0; i < n; ++i) EXPECT_EQ(t.w[i], t.x[i] * 0x1.0p-52) << i;
  EXPECT_EQ(t.x[n], 0.0);
  EXPECT_EQ(t.f[n], 1.0);
}

TEST(Ziggurat, SameSeedSameStreamOtherSeedOtherStream) {
  Rng a(42), b(42), c(43);
  int same = 0;
  for (int i = 0; i < 1000; ++i) {
    const double x = a.normal(), y = b.normal(), z = c.normal();
    EXPECT_EQ(x, y);
    same += x == z;
  }
  EXPECT_EQ(same, 0);
  Xoshiro256pp e(0);  // seed 0 is fine: the state comes from splitmix64, never all zero
  std::uint64_t any = 0;
  for (int i = 0; i < 4; ++i) any |= e();
  EXPECT_NE(any, 0u);
}

TEST(Ziggurat, UniformHasTheMomentsOfU01) {
  Rng rng(7);
  const int n = 1'000'000;
  double s = 0.0, s2 = 0.0, lo = 1.0, hi = 0.0;
  for (int i = 0; i < n; ++i) {
    const double u = rng.uniform();
    s += u;
    s2 += (u - 0.5) * (u - 0.5);
    lo = std::min(lo, u);
    hi = std::max(hi, u);
  }
  EXPECT_GE(lo, 0.0);
  EXPECT_LT(hi, 1.0);
  // Var u = 1/12; Var (u − ½)² = 1/80 − 1/144 = 1/180.
  EXPECT_LT(std::abs(s / n - 0.5), kZ * std::sqrt(1.0 / 12.0 / n));
  EXPECT_LT(std::abs(s2 / n - 1.0 / 12.0), kZ * std::sqrt(1.0 / 180.0 / n));
}

TEST(Ziggurat, MomentsOfTenMillionDrawsAreNormal) {
  Rng rng(20240607);
  double s1 = 0.0, s2 = 0.0, s3 = 0.0, s4 = 0.0, lag = 0.0, previous = 0.0;
  for (int i = 0; i < kDraws; ++i) {
    const double x = rng.normal();
    const double x2 = x * x;
    s1 += x;
    s2 += x2;
    s3 += x2 * x;
    s4 += x2 * x2;
    lag += x * previous;
    previous = x;
  }
  const double n = kDraws;
  const double mean = s1 / n;
  // Central moments from the raw ones (the mean is ~3e-4, so no cancellation worth the name).
  const double m2 = s2 / n - mean * mean;
  const double m3 = s3 / n - 3.0 * mean * s2 / n + 2.0 * mean * mean * mean;
  const double m4 = s4 / n - 4.0 * mean * s3 / n + 6.0 * mean * mean * s2 / n - 3.0 * mean * mean * mean * mean;
  const double skew = m3 / std::pow(m2, 1.5);
  const double kurt = m4 / (m2 * m2) - 3.0;
  EXPECT_LT(std::abs(mean), kZ * std::sqrt(1.0 / n)) << mean;
  EXPECT_LT(std::abs(m2 - 1.0), kZ * std::sqrt(2.0 / n)) << m2;
  EXPECT_LT(std::abs(skew), kZ * std::sqrt(6.0 / n)) << skew;
  EXPECT_LT(std::abs(kurt), kZ * std::sqrt(24.0 / n)) << kurt;
  EXPECT_LT(std::abs(lag / (n - 1)), kZ * std::sqrt(1.0 / n)) << lag / (n - 1);
}

TEST(Ziggurat, TailFractionsAreNormal) {
  // 3σ and 4σ lie in the layers' wedges, r = 3.654 starts the tail algorithm, and 4.5σ is deep in
  // it; each side is checked separately too, as the sign bit is shared with the layer's word.
  Rng rng(31337);
  const double cuts[] = {3.0, ZigguratTables::get().r, 4.0, 4.5};
  long long beyond[4] = {0, 0, 0, 0}, above[4] = {0, 0, 0, 0};
  for (int i = 0; i < kDraws; ++i) {
    const double x = rng.normal();
    for (int c = 0; c < 4; ++c) {
      beyond[c] += std::abs(x) > cuts[c];
      above[c] += x > cuts[c];
    }
  }
  for (int c = 0; c < 4; ++c) {
    for (int side = 0; side < 2; ++side) {
      const double p = side == 0 ? normal_tail(cuts[c]) : 0.5 * normal_tail(cuts[c]);
      const double count = static_cast<double>(side == 0 ? beyond[c] : above[c]);
      const double expected = kDraws * p, se = std::sqrt(kDraws * p * (1.0 - p));
      EXPECT_LT(std::abs(count - expected), kZ * se)
          << "beyond " << cuts[c] << (side == 0 ? " (both sides)" : " (upper)") << ": " << count << " vs " << expected;
    }
  }
}

TEST(Ziggurat, HistogramPassesChiSquare) {
  // 160 bins of 0.05 on [−4, 4] and the two tails: the smallest expected count is n·7.3e-6 = 73.
  Rng rng(8675309);
  const int inner = 160;
  const double lo = -4.0, width = 0.05;
  std::vector<long long> count(inner + 2, 0);
  for (int i = 0; i < kDraws; ++i) {
    const double x = rng.normal();
    int b;
    if (x < lo) b = 0;
    else if (x >= -lo) b = inner + 1;
    else b = 1 + std::min(inner - 1, static_cast<int>((x - lo) / width));
    ++count[b];
  }
  double chi2 = 0.0;
  for (int b = 0; b < inner + 2; ++b) {
    double p;
    if (b == 0) p = normal_cdf(lo);
    else if (b == inner + 1) p = normal_cdf(lo);
    else p = normal_cdf(lo + b * width) - normal_cdf(lo + (b - 1) * width);
    const double expected = kDraws * p;
    ASSERT_GT(expected, 70.0) << b;
    const double d = static_cast<double>(count[b]) - expected;
    chi2 += d * d / expected;
  }
  const double nu = inner + 1;
  EXPECT_GT(chi2, chi2_quantile(nu, -4.753)) << chi2;
  EXPECT_LT(chi2, chi2_quantile(nu, 4.753)) << chi2;
}
