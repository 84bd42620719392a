// Identification of Q, N, B, K, R from an Allan variance: iterated weighted NNLS on σ². docs/allan.md.
#include <Eigen/Dense>
#include <cmath>
#include <limits>
#include <numbers>

#include "fogcal/calib/allan.hpp"
#include "fogcal/model/units.hpp"

namespace fogcal::calib {

namespace {

constexpr int kTerms = 5;

Eigen::Matrix<double, 1, kTerms> basis(double tau) {
  Eigen::Matrix<double, 1, kTerms> a;
  a << 3.0 / (tau * tau), 1.0 / tau, 2.0 * std::numbers::ln2 / std::numbers::pi, tau / 3.0, tau * tau / 2.0;
  return a;
}

model::GyroNoise from_squares(const Eigen::Matrix<double, kTerms, 1>& c) {
  model::GyroNoise n;
  n.quantization = std::sqrt(std::max(0.0, c[0]));
  n.angle_random_walk = std::sqrt(std::max(0.0, c[1]));
  n.bias_instability = std::sqrt(std::max(0.0, c[2]));
  n.rate_random_walk = std::sqrt(std::max(0.0, c[3]));
  n.rate_ramp = std::sqrt(std::max(0.0, c[4]));
  return n;
}

struct Solution {
  Eigen::Matrix<double, kTerms, 1> c = Eigen::Matrix<double, kTerms, 1>::Zero();
  unsigned free_mask = 0;
  double chi2 = std::numeric_limits<double>::infinity();
};

// Exact NNLS for five unknowns: the best feasible unconstrained solution over every subset of free
// terms (the NNLS optimum is the unconstrained optimum on its own support).
Solution nnls(const Eigen::MatrixXd& A, const Eigen::VectorXd& b) {
  Solution best;
  const Eigen::Index n = A.rows();
  for (unsigned mask = 1; mask < (1u << kTerms); ++mask) {
    std::vector<int> cols;
    for (int k = 0; k < kTerms; ++k)
      if (mask & (1u << k)) cols.push_back(k);
    if (static_cast<Eigen::Index>(cols.size()) > n) continue;
    Eigen::MatrixXd As(n, static_cast<Eigen::Index>(cols.size()));
    for (std::size_t j = 0; j < cols.size(); ++j) As.col(static_cast<Eigen::Index>(j)) = A.col(cols[j]);
    const Eigen::VectorXd scale = As.colwise().norm().transpose();
    if ((scale.array() <= 0.0).any()) continue;
    const Eigen::MatrixXd An = As * scale.cwiseInverse().asDiagonal();
    const auto qr = An.colPivHouseholderQr();
    if (qr.rank() < An.cols()) continue;
    const Eigen::VectorXd x = qr.solve(b).cwiseQuotient(scale);
    if ((x.array() < 0.0).any()) continue;
    const double chi2 = (As * x - b).squaredNorm();
    if (chi2 < best.chi2) {
      best.chi2 = chi2;
      best.free_mask = mask;
      best.c.setZero();
      for (std::size_t j = 0; j < cols.size(); ++j) best.c[cols[j]] = x[static_cast<Eigen::Index>(j)];
    }
  }
  return best;
}

}  // namespace

NoiseFit fit_noise_terms(AllanResult& r, int max_iterations) {
  const Eigen::Index n = static_cast<Eigen::Index>(r.points.size());
  NoiseFit fit;
  if (n == 0) return fit;
  Eigen::MatrixXd A0(n, kTerms);
  for (Eigen::Index i = 0; i < n; ++i) A0.row(i) = basis(r.points[static_cast<std::size_t>(i)].tau);

  model::GyroNoise current{};  // no model yet: attach_confidence uses white FM EDF
  Solution sol;
  Eigen::VectorXd sd(n);  // model standard deviation of σ̂² at each τ
  for (int it = 0; it < std::max(1, max_iterations); ++it) {
    attach_confidence(r, current);
    for (Eigen::Index i = 0; i < n; ++i) {
      const AllanPoint& p = r.points[static_cast<std::size_t>(i)];
      double level = it == 0 ? p.avar : model::allan_variance(current, p.tau);
      if (!(level > 0.0)) level = std::max(p.avar, std::numeric_limits<double>::min());
      sd[i] = level * std::sqrt(2.0 / p.edf);
    }
    const Eigen::MatrixXd A = sd.cwiseInverse().asDiagonal() * A0;
    Eigen::VectorXd b(n);
    for (Eigen::Index i = 0; i < n; ++i) b[i] = r.points[static_cast<std::size_t>(i)].avar / sd[i];
    const Solution next = nnls(A, b);
    fit.iterations = it + 1;
    const bool converged = it > 0 && next.free_mask == sol.free_mask &&
                           ((next.c - sol.c).array().abs() <= 1e-6 * next.c.array().abs() + 1e-300).all();
    sol = next;
    current = from_squares(sol.c);
    if (converged) break;
  }
  attach_confidence(r, current);

  // Covariance of the squares: (AᵀWA)⁻¹ on the free terms; for a term at zero, its variance in
  // the fit with all five free (a 1σ upper limit). Scaled by the Birge ratio when χ²/dof > 1.
  const Eigen::MatrixXd A = sd.cwiseInverse().asDiagonal() * A0;
  int free_terms = 0;
  for (int k = 0; k < kTerms; ++k) free_terms += (sol.free_mask >> k) & 1u;
  fit.chi2 = sol.chi2;
  fit.dof = static_cast<int>(n) - free_terms;
  // The σ̂²(τ) of overlapping estimates share their data, so neighbouring points are correlated,
  // which (AᵀWA)⁻¹ ignores. Monte Carlo with the simulator (14 seeds, docs/allan.md) gave rms
  // z-scores of 1.5–2.2 at octave spacing: the variances are scaled by kCorrelation² per octave
  // density (points per octave of τ, at least 1).
  constexpr double kCorrelation = 2.0;
  const double octaves = std::log2(r.points.back().tau / r.points.front().tau);
  const double density = octaves > 0.0 ? std::max(1.0, static_cast<double>(n - 1) / octaves) : 1.0;
  const double birge = (fit.dof > 0 ? std::max(1.0, sol.chi2 / fit.dof) : 1.0) * kCorrelation * kCorrelation * density;
  Eigen::Matrix<double, kTerms, 1> var_c = Eigen::Matrix<double, kTerms, 1>::Constant(std::numeric_limits<double>::infinity());
  {
    std::vector<int> cols;
    for (int k = 0; k < kTerms; ++k)
      if (sol.free_mask & (1u << k)) cols.push_back(k);
    Eigen::MatrixXd As(n, static_cast<Eigen::Index>(cols.size()));
    for (std::size_t j = 0; j < cols.size(); ++j) As.col(static_cast<Eigen::Index>(j)) = A.col(cols[j]);
    const Eigen::MatrixXd cov = (As.transpose() * As).inverse();
    for (std::size_t j = 0; j < cols.size(); ++j)
      var_c[cols[j]] = cov(static_cast<Eigen::Index>(j), static_cast<Eigen::Index>(j)) * birge;
    if (n >= kTerms) {
      const Eigen::VectorXd scale = A.colwise().norm().transpose();
      const Eigen::MatrixXd An = A * scale.cwiseInverse().asDiagonal();
      const Eigen::MatrixXd ntn = An.transpose() * An;
      Eigen::FullPivLU<Eigen::MatrixXd> lu(ntn);
      if (lu.isInvertible()) {
        const Eigen::MatrixXd full = lu.inverse();
        for (int k = 0; k < kTerms; ++k)
          if (!(sol.free_mask & (1u << k))) var_c[k] = full(k, k) / (scale[k] * scale[k]) * birge;
      }
    }
  }

  fit.noise = current;
  struct Meta { const char* name; const char* si; const char* paper; double per_paper; };
  const Meta meta[kTerms] = {{"Q", "rad", "µrad", units::kMicroRad},
                             {"N", "rad/√s", "°/√h", units::kDegPerRootHour},
                             {"B", "rad/s", "°/h", units::kDegPerHour},
                             {"K", "rad/s^1.5", "°/h^1.5", units::kDegPerHourPow1_5},
                             {"R", "rad/s²", "°/h²", units::kDegPerHour2}};
  for (int k = 0; k < kTerms; ++k) {
    Term t;
    t.name = meta[k].name;
    t.unit_si = meta[k].si;
    t.paper_unit = meta[k].paper;
    t.at_bound = !(sol.free_mask & (1u << k));
    const double c = std::max(0.0, sol.c[k]), sc = std::sqrt(var_c[k]);
    t.value = std::sqrt(c);
    // 1σ of √c from c ± σ_c, the wider side (at c = 0: the upper limit √σ_c).
    const double upper = std::sqrt(c + sc) - t.value;
    const double lower = t.value - std::sqrt(std::max(0.0, c - sc));
    t.sigma = std::isfinite(sc) ? std::max(upper, lower) : std::numeric_limits<double>::infinity();
    t.paper_value = t.value / meta[k].per_paper;
    t.paper_sigma = t.sigma / meta[k].per_paper;
    fit.terms.push_back(t);
  }
  return fit;
}

}  // namespace fogcal::calib
