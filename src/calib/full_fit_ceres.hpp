#pragma once
// Internal to the full fit: the thin Ceres adapter (the only file of the fit that sees Ceres).
// It differentiates FitModel::predict with ceres::Jet, whitens residual and Jacobian with the
// lower Cholesky factor L of the observation covariance (r = L⁻¹(y − μ − f(p))), solves by
// Levenberg–Marquardt with dense QR, and computes the parameter covariance with DENSE_SVD.

#include <Eigen/Core>
#include <Eigen/Cholesky>
#include <optional>
#include <string>

#include "full_fit_model.hpp"

namespace fogcal::calib::detail {

struct WhitenedProblem {
  const FitModel* model = nullptr;
  Eigen::VectorXd target;              // y − μ
  Eigen::MatrixXd lower;               // L, Σ = L Lᵀ

  /// Whitened residuals and (optionally) their Jacobian (residuals × model->parameters).
  void evaluate(const double* p, Eigen::VectorXd& residuals, Eigen::MatrixXd* jacobian) const;
};

struct SolveReport {
  int iterations = 0;
  bool usable = false;  // Ceres reports a usable solution
  std::string brief;
};

SolveReport solve_least_squares(const WhitenedProblem& problem, Eigen::VectorXd& parameters, int max_iterations);

/// Covariance of the parameters at `parameters` from ceres::Covariance (DENSE_SVD);
/// nullopt when Compute() fails (rank-deficient or ill-conditioned).
std::optional<Eigen::MatrixXd> parameter_covariance(const WhitenedProblem& problem, const Eigen::VectorXd& parameters);

}  // namespace fogcal::calib::detail
