#include "fogcal/calib/observations.hpp"

#include <algorithm>
#include <cmath>

#include "fogcal/calib/plan.hpp"

namespace fogcal::calib {

namespace {

/// How many of the plan's steps are of kind `Step`.
template <class Step>
std::size_t count_of(const std::vector<PlanStep>& steps) {
  return static_cast<std::size_t>(
      std::count_if(steps.begin(), steps.end(), [](const PlanStep& s) { return std::holds_alternative<Step>(s); }));
}

}  // namespace

std::size_t Plan::static_count() const { return count_of<StaticStep>(steps); }
std::size_t Plan::turn_count() const { return count_of<TurnStep>(steps); }
std::size_t Plan::record_count() const { return count_of<RecordStep>(steps); }
std::size_t Plan::station_count() const { return count_of<StationStep>(steps); }

model::UpAxis nearest_up(double inclination, double toolface) {
  // Up in the body, C_n^b (0, 0, −1) for C_b^n = Rz(a) Ry(i) Rz(t): the direction of the specific
  // force at rest, f_b / g = (sin i cos t, −sin i sin t, −cos i) (docs/conventions.md).
  const Eigen::Vector3d up(std::sin(inclination) * std::cos(toolface), -std::sin(inclination) * std::sin(toolface),
                           -std::cos(inclination));
  Eigen::Index k = 0;
  up.cwiseAbs().maxCoeff(&k);
  return up[k] > 0 ? static_cast<model::UpAxis>(k) : static_cast<model::UpAxis>(k + 3);
}

void StaticAccumulator::add(double period, const Eigen::Vector3d& g, const Eigen::Vector3d& a, double temperature) {
  ++n_;
  duration_ += period;
  sum_gyro_ += g;
  sum_accel_ += a;
  const Eigen::Vector3d rg = g / period, ra = a / period;
  const double k = static_cast<double>(n_);
  const Eigen::Vector3d dg = rg - mean_g_, da = ra - mean_a_;
  mean_g_ += dg / k;
  mean_a_ += da / k;
  m2_g_ += dg.cwiseProduct(rg - mean_g_);
  m2_a_ += da.cwiseProduct(ra - mean_a_);
  temperature_sum_ += temperature;
}

void StaticAccumulator::finish(StaticPoint& p) const {
  p.samples = n_;
  p.duration = duration_;
  if (n_ == 0) return;
  // Count rates from exact count sums over the probe-clock duration.
  p.gyro_rate = sum_gyro_ / duration_;
  p.accel_rate = sum_accel_ / duration_;
  const double dof = n_ > 1 ? static_cast<double>(n_ - 1) : 1.0;
  p.gyro_spread = (m2_g_ / dof).cwiseSqrt();
  p.accel_spread = (m2_a_ / dof).cwiseSqrt();
  p.temperature = temperature_sum_ / static_cast<double>(n_);
}

}  // namespace fogcal::calib
