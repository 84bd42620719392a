// Identification of Q, N, B, K, R from an Allan variance: iterated weighted NNLS on σ². docs/allan.md.
#include <Eigen/Dense>
#include <cmath>
#include <limits>
#include <numbers>
#include <optional>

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
Solution nnls(const Eigen::MatrixXd& A, const Eigen::VectorXd& b, bool nonnegative) {
  Solution best;
  const Eigen::Index n = A.rows();
  for (unsigned mask = nonnegative ? 1 : (1u << kTerms) - 1; mask < (1u << kTerms); ++mask) {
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
    if (nonnegative && (x.array() < 0.0).any()) continue;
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

namespace {
// With many τ (`--taus all`, long lists) the fit uses a subset at most four points per octave:
// closer points are nearly perfectly correlated and add no information, and the covariance is
// O(points²).
AllanResult fitted_points(const AllanResult& all) {
  AllanResult r = all;
  if (all.points.size() > 48) {
    r.points.clear();
    for (const AllanPoint& p : all.points)
      if (r.points.empty() || p.tau >= r.points.back().tau * std::pow(2.0, 0.25)) r.points.push_back(p);
  }
  return r;
}
}  // namespace

AvarCovariance fit_covariance(const AllanResult& result, int threads) {
  return AvarCovariance(fitted_points(result), false, threads);
}

NoiseFit fit_noise_terms(AllanResult& all, int max_iterations, bool nonnegative, const AvarCovariance* prepared) {
  AllanResult r = fitted_points(all);
  const Eigen::Index n = static_cast<Eigen::Index>(r.points.size());
  NoiseFit fit;
  if (n == 0) return fit;
  Eigen::MatrixXd A0(n, kTerms);
  Eigen::VectorXd b0(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    A0.row(i) = basis(r.points[static_cast<std::size_t>(i)].tau);
    b0[i] = r.points[static_cast<std::size_t>(i)].avar;
  }
  std::optional<AvarCovariance> own;
  if (!prepared || prepared->size() != r.points.size()) own.emplace(r);
  const AvarCovariance& covariance = own ? *own : *prepared;

  // Whitening W with WᵀW = Σ⁻¹: the GLS problem min ‖W(Ac − b)‖² becomes an ordinary NNLS.
  Eigen::MatrixXd W;
  auto whiten_diagonal = [&] {  // first pass: var(σ̂²) = 2σ̂⁴/edf, white-FM EDF (attach_confidence's without a model)
    W = Eigen::MatrixXd::Zero(n, n);
    for (Eigen::Index i = 0; i < n; ++i) {
      const AllanPoint& p = r.points[static_cast<std::size_t>(i)];
      const double level = p.avar > 0.0 ? p.avar : std::numeric_limits<double>::min();
      W(i, i) = 1.0 / (level * std::sqrt(2.0 / edf_overlapping(PowerLaw::white_fm, r.phase_points, p.m)));
    }
  };
  auto whiten_model = [&](const model::GyroNoise& m) {
    const std::vector<double> c = covariance.at(m);
    Eigen::MatrixXd S(n, n);
    for (Eigen::Index i = 0; i < n; ++i)
      for (Eigen::Index j = 0; j < n; ++j) S(i, j) = c[static_cast<std::size_t>(i * n + j)];
    // Cholesky of the correlation matrix (scaled for conditioning); a hair of ridge if it is
    // numerically semi-definite (points whose σ̂² are almost perfectly correlated).
    Eigen::VectorXd sd = S.diagonal().cwiseMax(std::numeric_limits<double>::min()).cwiseSqrt();
    Eigen::MatrixXd C = sd.cwiseInverse().asDiagonal() * S * sd.cwiseInverse().asDiagonal();
    Eigen::LLT<Eigen::MatrixXd> llt(C);
    for (double ridge = 1e-12; llt.info() != Eigen::Success && ridge < 1.0; ridge *= 10.0)
      llt.compute(C + ridge * Eigen::MatrixXd::Identity(n, n));
    if (llt.info() != Eigen::Success) return false;
    // W = L⁻¹ D⁻¹ (C = LLᵀ, S = D C D).
    W = llt.matrixL().solve(Eigen::MatrixXd(sd.cwiseInverse().asDiagonal()));
    return true;
  };

  model::GyroNoise current{};
  Solution sol;
  whiten_diagonal();
  for (int it = 0; it < std::max(1, max_iterations); ++it) {
    if (it > 0 && !whiten_model(current)) break;
    const Solution next = nnls(W * A0, W * b0, nonnegative);
    fit.iterations = it + 1;
    const bool converged = it > 1 && next.free_mask == sol.free_mask &&
                           ((next.c - sol.c).array().abs() <= 1e-6 * next.c.array().abs() + 1e-300).all();
    sol = next;
    current = from_squares(sol.c);
    if (converged) break;
  }
  attach_confidence(all, current, &covariance);  // the same points when `all` has no more than the fit's

  // Covariance of the squares: (AᵀΣ⁻¹A)⁻¹ on the free terms, at the final model; for a term at
  // zero, its variance in the fit with all five free (a 1σ upper limit). If the model is rejected
  // (χ² above its 99 % quantile), the covariance is scaled by χ²/dof.
  whiten_model(current);
  const Eigen::MatrixXd A = W * A0;
  int free_terms = 0;
  for (int k = 0; k < kTerms; ++k) free_terms += (sol.free_mask >> k) & 1u;
  fit.chi2 = (A * sol.c - W * b0).squaredNorm();
  fit.dof = static_cast<int>(n) - free_terms;
  fit.p_value = fit.dof > 0 ? 1.0 - gamma_p(0.5 * fit.dof, 0.5 * fit.chi2) : 1.0;
  fit.rejected = fit.dof > 0 && fit.chi2 > chi2_quantile(1.0 - kFitRejection, fit.dof);
  fit.scale = fit.rejected ? fit.chi2 / fit.dof : 1.0;
  const double birge = fit.scale;
  Eigen::Matrix<double, kTerms, 1> var_c = Eigen::Matrix<double, kTerms, 1>::Constant(std::numeric_limits<double>::infinity());
  {
    std::vector<int> cols;
    for (int k = 0; k < kTerms; ++k)
      if (sol.free_mask & (1u << k)) cols.push_back(k);
    Eigen::MatrixXd As(n, static_cast<Eigen::Index>(cols.size()));
    for (std::size_t j = 0; j < cols.size(); ++j) As.col(static_cast<Eigen::Index>(j)) = A.col(cols[j]);
    // Columns scaled to unit norm first: the basis spans τ⁻² … τ² over many decades.
    const Eigen::VectorXd col_scale = As.colwise().norm().transpose().cwiseMax(std::numeric_limits<double>::min());
    const Eigen::MatrixXd Asn = As * col_scale.cwiseInverse().asDiagonal();
    const Eigen::MatrixXd cov = (Asn.transpose() * Asn).inverse();
    for (std::size_t j = 0; j < cols.size(); ++j) {
      const auto jj = static_cast<Eigen::Index>(j);
      var_c[cols[j]] = cov(jj, jj) / (col_scale[jj] * col_scale[jj]) * birge;
    }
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
    t.square = sol.c[k];
    const double c = std::max(0.0, sol.c[k]), sc = std::sqrt(var_c[k]);
    t.square_sigma = sc;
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
