// Covariance of the overlapping Allan variance estimates between τ, from the noise model.
// docs/allan.md §Covariance between τ.
//
// d^m_i = x_{i+2m} − 2x_{i+m} + x_i. For a Gaussian phase with generalized covariance K (defined up
// to a polynomial the second differences annihilate), Cov(d^a_i, d^b_j) = r(j − i) with
//   r(k) = Σ_s Σ_t h_a(s) h_b(t) K(k + t − s),  h_m = δ_0 − 2δ_m + δ_2m,
// and, with μ_m the mean of d^m (the ramp), Cov(d_a², d_b²) = 2r² + 4 μ_a μ_b r. Hence
//   Cov(σ̂²_a, σ̂²_b) = Σ_k count(k) (2 r(k)² + 4 μ_a μ_b r(k)) / (4 m_a² m_b² τ0⁴ n_a n_b),
// count(k) = number of (i, j) with 0 ≤ i < n_a, 0 ≤ j < n_b, j − i = k. r is linear in the squares
// c = (Q², N², B², K²), so the lag sums are kept per pair of types and the covariance at any model
// is a quadratic form.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <memory>
#include <numbers>
#include <utility>

#include "fogcal/calib/allan.hpp"
#include "parallel_for.hpp"

namespace fogcal::calib {

namespace {

constexpr int kTypes = 4;

// ln|t| of integers t ≠ 0, remembered: a pair's lag sum takes the logarithm at the lattice
// a·ma + b·mb + o (|a|, |b| ≤ 2, |o| ≤ 64) some three times over (nine stencil points for each of
// nine kinks' lags); looked up, the same doubles. Direct-mapped: a collision only computes again.
class IntegerLogs {
 public:
  IntegerLogs() { key_.fill(-1.0); }
  double operator()(double t) {
    const double a = std::abs(t);
    const auto slot = static_cast<std::size_t>(static_cast<std::uint64_t>(a) % kSlots);
    if (key_[slot] != a) {
      key_[slot] = a;
      value_[slot] = std::log(a);
    }
    return value_[slot];
  }

 private:
  static constexpr std::size_t kSlots = 4093;  // prime: the lattice's strides spread over the slots
  std::array<double, kSlots> key_, value_;
};

// The second difference with step m of each type's generalized covariance K (per unit c, in sample
// units u; the τ0 powers are applied by the caller):
//   white PM K = δ(u); white FM K = −|u|/2; flicker FM K = u² ln|u| / (2π); RW FM K = |u|³/12.
// Written so that no large terms cancel when u ≫ m. u and m are integers.
struct SecondDifference {
  double m;
  IntegerLogs& ln;
  void operator()(double u, double out[kTypes]) const {
    out[0] = (u == 0.0 ? 1.0 : 0.0) - 2.0 * (u == m ? 1.0 : 0.0) + (u == 2.0 * m ? 1.0 : 0.0);
    out[1] = -0.5 * (std::abs(u) - 2.0 * std::abs(u - m) + std::abs(u - 2.0 * m));
    const double v = u - m;  // centre of the stencil
    if (std::abs(v) > 64.0 * m) {
      // f = v² ln|v|: f(v+m) − 2f(v) + f(v−m) = m² f'' + m⁴ f''''/12 + m⁶ f⁽⁶⁾/360 + …
      const double r2 = (m / v) * (m / v);
      out[2] = m * m * (2.0 * ln(v) + 3.0 - r2 / 6.0 - r2 * r2 / 30.0) / (2.0 * std::numbers::pi);
    } else {
      auto f = [this](double t) { return t == 0.0 ? 0.0 : t * t * ln(t); };
      out[2] = (f(u) - 2.0 * f(u - m) + f(u - 2.0 * m)) / (2.0 * std::numbers::pi);
    }
    if (u >= 2.0 * m) out[3] = m * m * (u - m) / 2.0;  // |u|³ − 2|u−m|³ + |u−2m|³ = 6m²(u−m)
    else if (u <= 0.0) out[3] = m * m * (m - u) / 2.0;
    else out[3] = (std::abs(u * u * u) - 2.0 * std::abs(v * v * v) + std::abs((u - 2.0 * m) * (u - 2.0 * m) * (u - 2.0 * m))) / 12.0;
  }
};

// Integer lags at which the lag sum is evaluated, with trapezoid weights for the sum over every
// integer: all lags within 64 of a kink of r, then geometrically spaced (ratio 1.15). Each kink's
// lags are the same sorted offsets shifted: the runs are merged, not sorted.
void lag_nodes(std::int64_t lo, std::int64_t hi, const std::int64_t* kinks, int kink_count,
               std::vector<std::int64_t>& k, std::vector<double>& w) {
  const std::int64_t span = hi - lo;
  std::vector<std::int64_t> far;  // 74, 86, …: up to the first at or beyond the span
  for (double x = 64.0; x < static_cast<double>(span);) {
    x = std::ceil(x * 1.15);
    far.push_back(static_cast<std::int64_t>(x));
  }
  std::vector<std::int64_t> offsets;  // ascending
  offsets.reserve(2 * far.size() + 129);
  for (auto it = far.rbegin(); it != far.rend(); ++it) offsets.push_back(-*it);
  for (std::int64_t j = -64; j <= 64; ++j) offsets.push_back(j);
  offsets.insert(offsets.end(), far.begin(), far.end());
  k.clear();
  w.clear();
  k.push_back(lo);
  k.push_back(hi);
  for (int q = 0; q < kink_count; ++q) {
    const auto middle = static_cast<std::ptrdiff_t>(k.size());
    for (std::int64_t o : offsets)
      if (const std::int64_t v = kinks[q] + o; v >= lo && v <= hi) k.push_back(v);
    std::inplace_merge(k.begin(), k.begin() + middle, k.end());
  }
  k.erase(std::unique(k.begin(), k.end()), k.end());
  w.resize(k.size());
  for (std::size_t p = 0; p < k.size(); ++p) {
    const double before = p == 0 ? static_cast<double>(k[0] - 1) : static_cast<double>(k[p - 1]);
    const double after = p + 1 == k.size() ? static_cast<double>(k[p] + 1) : static_cast<double>(k[p + 1]);
    w[p] = (after - before) / 2.0;
  }
}

}  // namespace

std::size_t AvarCovariance::pair(std::size_t i, std::size_t j) const {
  if (i > j) std::swap(i, j);
  if (diagonal_only_) return i;
  return i * n_ - i * (i - 1) / 2 + (j - i);  // row-major upper triangle
}

AvarCovariance::AvarCovariance(const AllanResult& r, bool diagonal_only, int threads)
    : n_(r.points.size()), diagonal_only_(diagonal_only) {
  const double tau0 = r.sample_period;
  const double type_scale[kTypes] = {1.0, tau0, tau0 * tau0, tau0 * tau0 * tau0};
  const std::size_t pairs = diagonal_only ? n_ : n_ * (n_ + 1) / 2;
  G_.assign(pairs * kTypes * kTypes, 0.0);
  g_.assign(pairs * kTypes, 0.0);
  for (const AllanPoint& p : r.points) tau_.push_back(p.tau);
  // One job per row i (pairs (i, j ≥ i)); each pair is written to its own place, so the result
  // does not depend on the threads.
  detail::parallel_for(n_, threads, [&](std::size_t i) {
    std::vector<std::int64_t> nodes;
    std::vector<double> weights;
    auto logs = std::make_unique<IntegerLogs>();
    for (std::size_t j = i; j < (diagonal_only ? i + 1 : n_); ++j) {
      // a: the smaller factor (its second difference is taken first), b: the larger.
      const AllanPoint& A = r.points[r.points[i].m <= r.points[j].m ? i : j];
      const AllanPoint& B = r.points[r.points[i].m <= r.points[j].m ? j : i];
      const std::int64_t ma = A.m, mb = B.m, na = A.terms, nb = B.terms;
      if (na <= 0 || nb <= 0) continue;
      const std::int64_t kinks[9] = {0, -mb, -2 * mb, ma, ma - mb, ma - 2 * mb, 2 * ma, 2 * ma - mb, 2 * ma - 2 * mb};
      // r vanishes outside [−2mb, 2ma] except for flicker, whose tail falls as k⁻²: 16 (ma+mb) more.
      const std::int64_t tail = 16 * (ma + mb);
      const std::int64_t lo = std::max<std::int64_t>(-(na - 1), -2 * mb - tail);
      const std::int64_t hi = std::min<std::int64_t>(nb - 1, 2 * ma + tail);
      if (lo > hi) continue;
      lag_nodes(lo, hi, kinks, 9, nodes, weights);
      const SecondDifference D{static_cast<double>(ma), *logs};
      const double mbd = static_cast<double>(mb);
      double G[kTypes][kTypes] = {}, g[kTypes] = {};
      for (std::size_t p = 0; p < nodes.size(); ++p) {
        const std::int64_t k = nodes[p];
        const std::int64_t count = std::max<std::int64_t>(0, std::min(na, nb - k) - std::max<std::int64_t>(0, -k));
        if (count == 0) continue;
        const double kd = static_cast<double>(k);
        double d0[kTypes], d1[kTypes], d2[kTypes], rr[kTypes];
        D(kd, d0);
        D(kd + mbd, d1);
        D(kd + 2.0 * mbd, d2);
        const double wc = weights[p] * static_cast<double>(count);
        for (int a = 0; a < kTypes; ++a) rr[a] = (d0[a] - 2.0 * d1[a] + d2[a]) * type_scale[a];
        for (int a = 0; a < kTypes; ++a) {
          g[a] += wc * rr[a];
          for (int b = a; b < kTypes; ++b) G[a][b] += wc * rr[a] * rr[b];
        }
      }
      const double md_a = static_cast<double>(ma), md_b = static_cast<double>(mb);
      const double norm = 4.0 * md_a * md_a * md_b * md_b * tau0 * tau0 * tau0 * tau0 * static_cast<double>(na) *
                          static_cast<double>(nb);
      const std::size_t e = pair(i, j);
      for (int a = 0; a < kTypes; ++a) {
        // μ_a μ_b = R² ma² mb² τ0⁴: the ramp's cross term is c_R Σ_a c_a g_a / (na nb).
        g_[e * kTypes + a] = g[a] * 4.0 * md_a * md_a * md_b * md_b * tau0 * tau0 * tau0 * tau0 / norm;
        for (int b = 0; b < kTypes; ++b) G_[(e * kTypes + a) * kTypes + b] = 2.0 * (a <= b ? G[a][b] : G[b][a]) / norm;
      }
    }
  });
}

double AvarCovariance::element(std::size_t e, const model::GyroNoise& n) const {
  const double c[kTypes] = {n.quantization * n.quantization, n.angle_random_walk * n.angle_random_walk,
                            n.bias_instability * n.bias_instability, n.rate_random_walk * n.rate_random_walk};
  const double c_ramp = n.rate_ramp * n.rate_ramp;
  double v = 0.0;
  for (int a = 0; a < kTypes; ++a) {
    v += c_ramp * c[a] * g_[e * kTypes + a];
    for (int b = 0; b < kTypes; ++b) v += c[a] * c[b] * G_[(e * kTypes + a) * kTypes + b];
  }
  return v;
}

std::vector<double> AvarCovariance::at(const model::GyroNoise& n) const {
  std::vector<double> out(n_ * n_, 0.0);
  for (std::size_t i = 0; i < n_; ++i)
    for (std::size_t j = diagonal_only_ ? i : 0; j < (diagonal_only_ ? i + 1 : n_); ++j)
      out[i * n_ + j] = element(pair(i, j), n);
  return out;
}

std::vector<double> AvarCovariance::variances(const model::GyroNoise& n) const {
  std::vector<double> out(n_);
  for (std::size_t i = 0; i < n_; ++i) out[i] = element(pair(i, i), n);
  return out;
}

}  // namespace fogcal::calib
