// The outlier-shift test of the full fit (see full_fit_diagnostics.hpp).
#include "full_fit_diagnostics.hpp"

#include <Eigen/Eigenvalues>
#include <Eigen/QR>
#include <algorithm>
#include <cmath>
#include <sstream>

#include "fogcal/calib/full_fit.hpp"
#include "fogcal/model/units.hpp"

namespace fogcal::calib::detail {

namespace {

Eigen::MatrixXd orthonormal_basis(const Eigen::MatrixXd& design) {
  Eigen::HouseholderQR<Eigen::MatrixXd> qr(design);
  return qr.householderQ() * Eigen::MatrixXd::Identity(design.rows(), design.cols());
}

// T_g of one observation (whitened columns `e`) against the residual `resid` of the design with
// orthonormal basis `q`: bᵀ (AᵀA)⁺ b, A = (I − QQᵀ) e, b = Aᵀ resid; eigenvalues below 1e-10 of the
// largest count as zero (a component the design already explains carries no degree of freedom).
ShiftStatistic shift_statistic(const Eigen::MatrixXd& q, const Eigen::VectorXd& resid, const Eigen::MatrixXd& e) {
  const Eigen::MatrixXd a = e - q * (q.transpose() * e);
  const Eigen::VectorXd b = a.transpose() * resid;
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(a.transpose() * a);
  const Eigen::VectorXd& lambda = eig.eigenvalues();
  const double top = lambda.maxCoeff();
  const Eigen::VectorXd proj = eig.eigenvectors().transpose() * b;
  ShiftStatistic s;
  for (Eigen::Index i = 0; i < lambda.size(); ++i)
    if (top > 0.0 && lambda[i] > 1e-10 * top) {
      s.chi2 += proj[i] * proj[i] / lambda[i];
      ++s.dof;
    }
  return s;
}

}  // namespace

OutlierShiftTest::OutlierShiftTest(const WhitenedProblem& all)
    : problem_(all), groups_(static_cast<std::size_t>(all.model->residuals() / 6)) {
  const Eigen::Index m = all.model->residuals();
  lower_inverse_ = all.lower.triangularView<Eigen::Lower>().solve(Eigen::MatrixXd::Identity(m, m));
}

void OutlierShiftTest::linearise(const Eigen::VectorXd& parameters) {
  problem_.evaluate(parameters.data(), residuals_, &jacobian_);
}

Eigen::MatrixXd OutlierShiftTest::columns(std::size_t g) const {
  return lower_inverse_.middleCols(static_cast<Eigen::Index>(6 * g), 6);
}

Eigen::MatrixXd OutlierShiftTest::design(const std::vector<bool>& shifted) const {
  Eigen::Index extra = 0;
  for (std::size_t g = 0; g < groups_; ++g) extra += shifted[g] ? 6 : 0;
  Eigen::MatrixXd d(jacobian_.rows(), jacobian_.cols() + extra);
  d.leftCols(jacobian_.cols()) = jacobian_;
  Eigen::Index col = jacobian_.cols();
  for (std::size_t g = 0; g < groups_; ++g)
    if (shifted[g]) {
      d.middleCols(col, 6) = columns(g);
      col += 6;
    }
  return d;
}

void OutlierShiftTest::statistics(const std::vector<bool>& shifted, std::vector<ShiftStatistic>& out) const {
  const Eigen::MatrixXd q = orthonormal_basis(design(shifted));
  const Eigen::VectorXd resid = residuals_ - q * (q.transpose() * residuals_);
  out.resize(groups_);
  for (std::size_t g = 0; g < groups_; ++g)
    if (!shifted[g]) out[g] = shift_statistic(q, resid, columns(g));
}

ShiftStatistic OutlierShiftTest::statistic_against_others(const std::vector<bool>& shifted, std::size_t g) const {
  std::vector<bool> others = shifted;
  others[g] = false;
  const Eigen::MatrixXd q = orthonormal_basis(design(others));
  const Eigen::VectorXd resid = residuals_ - q * (q.transpose() * residuals_);
  return shift_statistic(q, resid, columns(g));
}

double normal_equivalent(double chi2, int k) {
  if (k <= 0) return 0.0;
  const double c = 2.0 / (9.0 * k);
  return (std::cbrt(chi2 / k) - (1.0 - c)) / std::sqrt(c);
}

double spread_weight_scale(const std::vector<ShiftStatistic>& stats, const std::vector<bool>& flagged) {
  std::vector<double> ratios;
  for (std::size_t g = 0; g < stats.size(); ++g)
    if (!flagged[g] && stats[g].dof > 0) {
      const double k = stats[g].dof, c = 1.0 - 2.0 / (9.0 * k);  // median of χ²(k)/k ≈ c³ (Wilson–Hilferty)
      ratios.push_back(stats[g].chi2 / k / (c * c * c));
    }
  if (ratios.empty()) return 1.0;
  std::nth_element(ratios.begin(), ratios.begin() + static_cast<std::ptrdiff_t>(ratios.size() / 2), ratios.end());
  return std::max(1.0, ratios[ratios.size() / 2]);
}

std::size_t worst_beyond(const std::vector<ShiftStatistic>& stats, const std::vector<bool>& flagged, double scale,
                         double threshold) {
  double worst = -1e300;
  std::size_t worst_g = stats.size();
  for (std::size_t g = 0; g < stats.size(); ++g) {
    if (flagged[g]) continue;
    const double z = normal_equivalent(stats[g].chi2 / scale, stats[g].dof);
    if (z > worst) {
      worst = z;
      worst_g = g;
    }
  }
  return worst_g < stats.size() && worst > threshold ? worst_g : stats.size();
}

}  // namespace fogcal::calib::detail

namespace fogcal::calib {

std::vector<std::string> implausibilities(const FullFitResult& fit, const PlausibilityBounds& bounds) {
  std::vector<std::string> found;
  const double scale_ppm = bounds.scale_error * 1e6, misalign_arcsec = bounds.misalignment / units::kArcsec;
  for (const EstimatedValue& v : fit.values) {
    std::ostringstream line;
    line.precision(6);
    if (v.unit == "ppm" && v.name.find(".scale_error") != std::string::npos && std::abs(v.value) > scale_ppm)
      line << v.name << " = " << v.value << " ppm, beyond ±" << scale_ppm << " ppm";
    else if (v.unit == "arcsec" && v.name.find(".misalign_") != std::string::npos && std::abs(v.value) > misalign_arcsec)
      line << v.name << " = " << v.value / 3600.0 << " deg, beyond ±" << misalign_arcsec / 3600.0 << " deg";
    if (!line.str().empty()) found.push_back(line.str());
  }
  const std::size_t flagged = fit.flagged().size(), all = fit.diagnostics.size();
  if (fit.chi2_per_dof > bounds.chi2_per_dof && all > 0 &&
      static_cast<double>(flagged) > bounds.flagged_fraction * static_cast<double>(all)) {
    std::ostringstream line;
    line.precision(4);
    line << "chi2/dof " << fit.chi2_per_dof << " with " << flagged << " of " << all
         << " observations flagged: the model does not describe these data at all";
    found.push_back(line.str());
  }
  return found;
}

}  // namespace fogcal::calib
