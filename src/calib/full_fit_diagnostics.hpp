#pragma once
// Internal to the full fit: the outlier-shift test of every observation (docs/model.md
// §Diagnostics). With a full Σ a point's whitened residuals mix with everyone's, so each
// observation g (its 6 components) gets the GLS leave-one-out statistic of the whitened
// linearised problem: with E_g the whitened columns L⁻¹ of its components, M the projector off
// the design's column space and A = M E_g,  T_g = (Aᵀ r)ᵀ (AᵀA)⁺ (Aᵀ r) ~ χ²(rank AᵀA).

#include <Eigen/Core>
#include <cstddef>
#include <utility>
#include <vector>

#include "full_fit_ceres.hpp"

namespace fogcal::calib::detail {

/// A statistic and its degrees of freedom.
struct ShiftStatistic {
  double chi2 = 0.0;
  int dof = 0;
};

class OutlierShiftTest {
 public:
  /// For the whitened problem of all observations (6 residuals each).
  explicit OutlierShiftTest(const WhitenedProblem& all);

  std::size_t observations() const { return groups_; }
  /// Linearise at `parameters`: the whitened residuals and Jacobian the statistics refer to.
  void linearise(const Eigen::VectorXd& parameters);
  /// The statistic of every observation not in `shifted`, against the design made of the
  /// Jacobian and a free shift of each `shifted` observation (a shifted one is as good as
  /// excluded). Entries of `shifted` observations are left alone.
  void statistics(const std::vector<bool>& shifted, std::vector<ShiftStatistic>& out) const;
  /// The statistic of `g` against the Jacobian and the shifts of every other `shifted` one.
  ShiftStatistic statistic_against_others(const std::vector<bool>& shifted, std::size_t g) const;

 private:
  Eigen::MatrixXd design(const std::vector<bool>& shifted) const;
  Eigen::MatrixXd columns(std::size_t g) const;

  const WhitenedProblem& problem_;
  std::size_t groups_ = 0;
  Eigen::MatrixXd lower_inverse_;  // L⁻¹: column block g is E_g
  Eigen::VectorXd residuals_;
  Eigen::MatrixXd jacobian_;
};

/// Equivalent normal deviate of a χ²(k) value (Wilson–Hilferty); 0 for k ≤ 0.
double normal_equivalent(double chi2, int k);

/// The scale the statistics are divided by: without a noise model (sample-spread weights) a
/// robust χ²/ν, the median of T_g/k over the median of χ²(k)/k and at least 1, taken over the
/// observations not `flagged`, so that one bad observation cannot hide itself.
double spread_weight_scale(const std::vector<ShiftStatistic>& stats, const std::vector<bool>& flagged);

/// The observation not `flagged` whose scaled statistic is the largest normal deviate above
/// `threshold`; stats.size() when none is.
std::size_t worst_beyond(const std::vector<ShiftStatistic>& stats, const std::vector<bool>& flagged, double scale,
                         double threshold);

}  // namespace fogcal::calib::detail
