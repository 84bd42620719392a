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

// x less its least-squares quadratic in the sample index (numpy.polyfit(t, x, 2)'s residual), with
// the discrete orthogonal (Gram) polynomials 1, t − c, (t − c)² − (M² − 1)/12 over t = 0 … M−1.
void remove_quadratic(std::vector<double>& x) {
  const auto M = static_cast<long double>(x.size());
  const long double c = (M - 1.0L) / 2.0L, q = (M * M - 1.0L) / 12.0L;
  long double s0 = 0.0L, s1 = 0.0L, s2 = 0.0L;
  for (std::size_t t = 0; t < x.size(); ++t) {
    const long double p1 = static_cast<long double>(t) - c, p2 = p1 * p1 - q;
    s0 += x[t];
    s1 += x[t] * p1;
    s2 += x[t] * p2;
  }
  const long double n1 = M * (M * M - 1.0L) / 12.0L, n2 = M * (M * M - 1.0L) * (M * M - 4.0L) / 180.0L;
  const long double a0 = s0 / M, a1 = n1 > 0 ? s1 / n1 : 0.0L, a2 = n2 > 0 ? s2 / n2 : 0.0L;
  for (std::size_t t = 0; t < x.size(); ++t) {
    const long double p1 = static_cast<long double>(t) - c;
    x[t] = static_cast<double>(x[t] - (a0 + a1 * p1 + a2 * (p1 * p1 - q)));
  }
}

// Riley & Greenhall's eq. (2): Σ (z_n − z̄)(z_{n+1} − z̄) / Σ (z_n − z̄)².
double lag1_autocorrelation(const std::vector<double>& z) {
  long double mean = 0.0L;
  for (double v : z) mean += v;
  mean /= static_cast<long double>(z.size());
  long double a = 0.0L, b = 0.0L;
  for (std::size_t n = 0; n < z.size(); ++n) {
    const long double u = z[n] - mean;
    b += u * u;
    if (n + 1 < z.size()) a += u * (z[n + 1] - mean);
  }
  return b > 0.0L ? static_cast<double>(a / b) : 0.0;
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
