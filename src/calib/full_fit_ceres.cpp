// The Ceres adapter of the full fit (see full_fit_ceres.hpp).
#include "full_fit_ceres.hpp"

#include <ceres/ceres.h>
#include <ceres/covariance.h>
#include <ceres/jet.h>

#include <vector>

namespace fogcal::calib::detail {

namespace {

// The prediction and its Jacobian (−∂f/∂p, m × n) with Jets of N ≥ n parts: the smallest size
// that holds the parameters, since a Jet's cost grows with N.
template <int N>
void predict_with_jacobian(const FitModel& model, const double* p, Eigen::VectorXd& predicted,
                           Eigen::MatrixXd& jacobian) {
  using Jet = ceres::Jet<double, N>;
  const int n = model.parameters, m = model.residuals();
  std::vector<Jet> x(N), out(static_cast<std::size_t>(m));
  for (int k = 0; k < N; ++k) x[static_cast<std::size_t>(k)] = Jet(k < n ? p[k] : 0.0, k);
  model.predict(x.data(), out.data());
  predicted.resize(m);
  jacobian.resize(m, n);
  for (int i = 0; i < m; ++i) {
    const Jet& o = out[static_cast<std::size_t>(i)];
    predicted[i] = o.a;
    for (int k = 0; k < n; ++k) jacobian(i, k) = -o.v[k];
  }
}

}  // namespace

void WhitenedProblem::evaluate(const double* p, Eigen::VectorXd& residuals, Eigen::MatrixXd* jacobian) const {
  const int m = model->residuals();
  residuals.resize(m);
  Eigen::VectorXd predicted(m);
  if (jacobian == nullptr) {
    model->predict(p, predicted.data());
  } else if (model->parameters <= kMaxParameters) {
    predict_with_jacobian<kMaxParameters>(*model, p, predicted, *jacobian);
  } else {
    predict_with_jacobian<kMaxJointParameters>(*model, p, predicted, *jacobian);
  }
  residuals = lower.triangularView<Eigen::Lower>().solve(target - predicted);
  if (jacobian != nullptr) lower.triangularView<Eigen::Lower>().solveInPlace(*jacobian);
}

namespace {

class WhitenedCost final : public ceres::CostFunction {
 public:
  explicit WhitenedCost(const WhitenedProblem& problem) : problem_(problem) {
    set_num_residuals(problem.model->residuals());
    mutable_parameter_block_sizes()->push_back(problem.model->parameters);
  }
  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    Eigen::VectorXd r;
    if (jacobians != nullptr && jacobians[0] != nullptr) {
      Eigen::MatrixXd j;
      problem_.evaluate(parameters[0], r, &j);
      // Ceres wants the Jacobian row-major.
      Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
          jacobians[0], j.rows(), j.cols()) = j;
    } else {
      problem_.evaluate(parameters[0], r, nullptr);
    }
    Eigen::Map<Eigen::VectorXd>(residuals, r.size()) = r;
    return r.allFinite();
  }

 private:
  const WhitenedProblem& problem_;
};

void build(ceres::Problem& problem, const WhitenedProblem& whitened, Eigen::VectorXd& parameters) {
  problem.AddResidualBlock(new WhitenedCost(whitened), nullptr, parameters.data());
}

}  // namespace

SolveReport solve_least_squares(const WhitenedProblem& whitened, Eigen::VectorXd& parameters, int max_iterations) {
  ceres::Problem problem;
  build(problem, whitened, parameters);
  ceres::Solver::Options options;
  options.linear_solver_type = ceres::DENSE_QR;
  options.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
  options.max_num_iterations = max_iterations;
  options.function_tolerance = 1e-16;
  options.gradient_tolerance = 1e-20;
  options.parameter_tolerance = 1e-14;
  options.num_threads = 1;
  options.logging_type = ceres::SILENT;
  options.minimizer_progress_to_stdout = false;
  ceres::Solver::Summary summary;
  ceres::Solve(options, &problem, &summary);
  SolveReport report;
  report.iterations = static_cast<int>(summary.iterations.size());
  report.usable = summary.IsSolutionUsable();
  report.brief = summary.BriefReport();
  return report;
}

std::optional<Eigen::MatrixXd> parameter_covariance(const WhitenedProblem& whitened, const Eigen::VectorXd& solution) {
  Eigen::VectorXd parameters = solution;
  ceres::Problem problem;
  build(problem, whitened, parameters);
  ceres::Covariance::Options options;
  options.algorithm_type = ceres::DENSE_SVD;
  options.null_space_rank = 0;  // a rank-deficient problem fails Compute() instead of being pseudo-inverted
  options.num_threads = 1;
  ceres::Covariance covariance(options);
  std::vector<std::pair<const double*, const double*>> blocks{{parameters.data(), parameters.data()}};
  if (!covariance.Compute(blocks, &problem)) return std::nullopt;
  const int n = static_cast<int>(parameters.size());
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> c(n, n);
  if (!covariance.GetCovarianceBlock(parameters.data(), parameters.data(), c.data())) return std::nullopt;
  return Eigen::MatrixXd(c);
}

}  // namespace fogcal::calib::detail
