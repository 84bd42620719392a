// Power-law noise type per τ by the lag-1 autocorrelation (Riley & Greenhall 2004). docs/allan.md.
#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "fogcal/calib/allan.hpp"
#include "parallel_for.hpp"

namespace fogcal::calib {

namespace {

// x_0, x_m, x_2m, … (at most max_points of them), as allantools' x[0:len(x):af].
std::vector<double> decimated(const PhaseSource& phase, std::int64_t m, std::int64_t max_points) {
  const std::int64_t N = phase.size();
  const std::int64_t M = std::min((N + m - 1) / m, max_points);
  std::vector<double> out(static_cast<std::size_t>(std::max<std::int64_t>(M, 0)));
  if (M <= 0) return out;
  const std::int64_t span = (M - 1) * m + 1;
  if (const double* x = phase.data()) {
    // A mapped source maps whole pages (and their neighbours) at each touch: release as it goes.
    constexpr std::int64_t kRelease = std::int64_t{1} << 17;
    std::int64_t released = 0;
    for (std::int64_t k = 0; k < M; ++k) {
      out[static_cast<std::size_t>(k)] = x[k * m];
      if (k * m - released >= kRelease) {
        phase.release(released, k * m - released);
        released = k * m;
      }
    }
    phase.release(released, span - released);
  } else if (m <= 4096) {  // dense enough to read in chunks
    constexpr std::int64_t kChunk = std::int64_t{1} << 16;
    std::vector<double> chunk;
    for (std::int64_t first = 0; first < span; first += kChunk) {
      chunk.resize(static_cast<std::size_t>(std::min(kChunk, span - first)));
      phase.read(first, chunk);
      for (std::int64_t i = (first + m - 1) / m * m; i < first + static_cast<std::int64_t>(chunk.size()); i += m)
        out[static_cast<std::size_t>(i / m)] = chunk[static_cast<std::size_t>(i - first)];
    }
  } else {
    for (std::int64_t k = 0; k < M; ++k) phase.read(k * m, std::span<double>(&out[static_cast<std::size_t>(k)], 1));
  }
  return out;
}

// The sums below in double, four at a time (independent additions the compiler vectorises):
// δ decides between types 0.25 apart, and 65 536 terms lose ~10^-14 of it. (They were long double,
// x87, one at a time: 17 ms of a 10^7-sample record's 0.3 s; numpy, allantools' peer, sums in double.)
constexpr std::size_t kLanes = 4;
double lanes_total(const double (&l)[kLanes]) { return (l[0] + l[1]) + (l[2] + l[3]); }

// x less its least-squares quadratic in the sample index (numpy.polyfit(t, x, 2)'s residual), with
// the discrete orthogonal (Gram) polynomials 1, t − c, (t − c)² − (M² − 1)/12 over t = 0 … M−1.
void remove_quadratic(std::vector<double>& x) {
  const std::size_t n = x.size();
  const auto M = static_cast<double>(n);
  const double c = (M - 1.0) / 2.0, q = (M * M - 1.0) / 12.0;
  double s0[kLanes] = {}, s1[kLanes] = {}, s2[kLanes] = {};
  std::size_t t = 0;
  for (; t + kLanes <= n; t += kLanes)
    for (std::size_t j = 0; j < kLanes; ++j) {
      const double p1 = static_cast<double>(t + j) - c, p2 = p1 * p1 - q;
      s0[j] += x[t + j];
      s1[j] += x[t + j] * p1;
      s2[j] += x[t + j] * p2;
    }
  for (; t < n; ++t) {
    const double p1 = static_cast<double>(t) - c, p2 = p1 * p1 - q;
    s0[0] += x[t];
    s1[0] += x[t] * p1;
    s2[0] += x[t] * p2;
  }
  const double n1 = M * (M * M - 1.0) / 12.0, n2 = M * (M * M - 1.0) * (M * M - 4.0) / 180.0;
  const double a0 = lanes_total(s0) / M, a1 = n1 > 0 ? lanes_total(s1) / n1 : 0.0, a2 = n2 > 0 ? lanes_total(s2) / n2 : 0.0;
  for (t = 0; t < n; ++t) {
    const double p1 = static_cast<double>(t) - c;
    x[t] -= a0 + a1 * p1 + a2 * (p1 * p1 - q);
  }
}

// Riley & Greenhall's eq. (2): Σ (z_n − z̄)(z_{n+1} − z̄) / Σ (z_n − z̄)².
double lag1_autocorrelation(const std::vector<double>& z) {
  const std::size_t n = z.size();
  double sum[kLanes] = {};
  std::size_t i = 0;
  for (; i + kLanes <= n; i += kLanes)
    for (std::size_t j = 0; j < kLanes; ++j) sum[j] += z[i + j];
  for (; i < n; ++i) sum[0] += z[i];
  const double mean = lanes_total(sum) / static_cast<double>(n);
  double a[kLanes] = {}, b[kLanes] = {};
  i = 0;
  for (; i + kLanes < n; i += kLanes)  // z[i + j + 1] within z
    for (std::size_t j = 0; j < kLanes; ++j) {
      const double u = z[i + j] - mean;
      b[j] += u * u;
      a[j] += u * (z[i + j + 1] - mean);
    }
  for (; i < n; ++i) {
    const double u = z[i] - mean;
    b[0] += u * u;
    if (i + 1 < n) a[0] += u * (z[i + 1] - mean);
  }
  const double bb = lanes_total(b);
  return bb > 0.0 ? lanes_total(a) / bb : 0.0;
}

}  // namespace

std::string noise_type_name(int alpha) {
  switch (alpha) {
    case 2: return "white PM";
    case 1: return "flicker PM";
    case 0: return "white FM";
    case -1: return "flicker FM";
    case -2: return "RW FM";
    default: return "alpha " + std::to_string(alpha);
  }
}

void identify_noise(const PhaseSource& phase, AllanResult& result, std::int64_t max_points, int threads) {
  constexpr int kMaxDifferences = 2;  // for the Allan variances (d = 2 of the estimator)
  detail::parallel_for(result.points.size(), threads, [&](std::size_t i) {
    AllanPoint& p = result.points[i];
    p.noise = NoiseType{};
    std::vector<double> z = decimated(phase, p.m, std::max<std::int64_t>(max_points, kMinNoiseIdPoints));
    p.noise.points = static_cast<std::int64_t>(z.size());
    if (p.noise.points < kMinNoiseIdPoints) return;
    remove_quadratic(z);
    for (int d = 0;; ++d) {
      const double r1 = lag1_autocorrelation(z);
      const double delta = r1 / (1.0 + r1);
      if (delta < 0.25 || d >= kMaxDifferences) {
        p.noise.identified = true;
        p.noise.differences = d;
        p.noise.delta = delta;
        p.noise.alpha_estimate = 2.0 - 2.0 * (delta + d);
        p.noise.alpha = 2 - static_cast<int>(std::nearbyint(2.0 * delta)) - 2 * d;  // numpy.round: half to even
        break;
      }
      for (std::size_t n = 0; n + 1 < z.size(); ++n) z[n] = z[n + 1] - z[n];  // numpy.diff
      z.pop_back();
    }
  });
}

}  // namespace fogcal::calib
