#include "fogcal/calib/verification.hpp"

#include <algorithm>
#include <cmath>

#include "fogcal/calib/full_fit.hpp"
#include "fogcal/model/attitude.hpp"
#include "fogcal/model/rotation.hpp"
#include "fogcal/model/stand.hpp"
#include "fogcal/model/units.hpp"

namespace fogcal::calib {

namespace {

using units::kArcmin;
using units::kDeg;
using Parameters = Eigen::Matrix<double, CalibrationKnowledge::kParameters, 1>;

model::CoefficientSet coefficients_of(const Parameters& p, const model::NominalScales& nominal) {
  return model::coefficients_from_values(p.data(), nominal);
}

ToolAngles angles_of(const Eigen::Matrix3d& c_bn) {
  const model::ToolAttitude t = model::attitude_from_matrix(c_bn);
  return {t.inclination, t.azimuth, t.toolface, model::gyro_toolface(c_bn)};
}

/// The error of every angle, measured − reference, the turning ones wrapped into (−π, π].
Eigen::Vector4d difference(const ToolAngles& measured, const ToolAngles& reference) {
  Eigen::Vector4d e;
  for (Angle a : kAngles) {
    const double d = angle_of(measured, a) - angle_of(reference, a);
    e[static_cast<int>(a)] = a == Angle::Inclination ? d : model::wrap_pi(d);
  }
  return e;
}

}  // namespace

model::CoefficientSet CalibrationKnowledge::coefficients() const { return coefficients_of(values, nominal); }
double CalibrationKnowledge::north_offset() const { return values[fit_blocks::kNorthOffset.offset] * kDeg; }
double CalibrationKnowledge::tilt_north() const { return values[fit_blocks::kTiltNorth.offset] * kArcmin; }
double CalibrationKnowledge::tilt_east() const { return values[fit_blocks::kTiltEast.offset] * kArcmin; }

const char* to_string(Angle a) {
  switch (a) {
    case Angle::Inclination: return "inclination";
    case Angle::Azimuth: return "azimuth";
    case Angle::Toolface: return "toolface";
    case Angle::GyroToolface: return "gyro_toolface";
  }
  return "?";
}

double& angle_of(ToolAngles& t, Angle a) {
  switch (a) {
    case Angle::Inclination: return t.inclination;
    case Angle::Azimuth: return t.azimuth;
    case Angle::Toolface: return t.toolface;
    case Angle::GyroToolface: break;
  }
  return t.gyro_toolface;
}
double angle_of(const ToolAngles& t, Angle a) { return angle_of(const_cast<ToolAngles&>(t), a); }

ToolAngles stand_attitude(const StandAngles& e, double north_offset, double tilt_north, double tilt_east) {
  const Eigen::Matrix3d tilt = model::rot_vec(Eigen::Vector3d(tilt_north, tilt_east, 0.0));
  return angles_of(tilt * model::rot_z(north_offset + e.azimuth) * model::rot_y(e.inclination) * model::rot_z(e.toolface));
}

ToolAngles measured_attitude(const model::CoefficientSet& c, const Eigen::Vector3d& accel_rate, const Eigen::Vector3d& gyro_rate) {
  model::CountRates n;
  n.accel = accel_rate;
  n.gyro = gyro_rate;
  const model::BodyMotion m = c.motion(n);
  const model::Survey s = model::survey_from_sensors(m.specific_force, m.rate);
  return {s.inclination, s.azimuth, s.toolface, s.gyro_toolface};
}

Tolerances Tolerances::defaults() {
  return {0.15 * kDeg, 1.5 * kDeg, 0.02 * kDeg, 0.3 * kDeg, 3.0 * kDeg, 1.0 * kDeg};
}

StationCheck check_station(const CalibrationKnowledge& k, const StationInput& in, const Tolerances& tol) {
  constexpr int kP = CalibrationKnowledge::kParameters;
  namespace fb = fit_blocks;
  // The error as a function of everything uncertain: the calibration's parameters (coefficients
  // and stand), the station's mean count rates and its encoder angles.
  auto error = [&](const Parameters& p, const Eigen::Matrix<double, 6, 1>& rates, const StandAngles& enc) {
    const ToolAngles reference =
        stand_attitude(enc, p[fb::kNorthOffset.offset] * kDeg, p[fb::kTiltNorth.offset] * kArcmin, p[fb::kTiltEast.offset] * kArcmin);
    const ToolAngles measured = measured_attitude(coefficients_of(p, k.nominal), rates.head<3>(), rates.tail<3>());
    return difference(measured, reference);
  };
  Eigen::Matrix<double, 6, 1> rates;
  rates << in.accel_rate, in.gyro_rate;

  // Central differences, each step one standard deviation of its input (the error is smooth and
  // nearly linear over it; an input with no uncertainty contributes nothing).
  Eigen::Matrix<double, 4, kP> jp = Eigen::Matrix<double, 4, kP>::Zero();
  for (int i = 0; i < kP; ++i) {
    const double h = std::sqrt(k.covariance(i, i));
    if (!(h > 0.0)) continue;
    Parameters plus = k.values, minus = k.values;
    plus[i] += h;
    minus[i] -= h;
    jp.col(i) = (error(plus, rates, in.encoder) - error(minus, rates, in.encoder)) / (2.0 * h);
  }
  Eigen::Matrix<double, 4, 6> jn = Eigen::Matrix<double, 4, 6>::Zero();
  for (int i = 0; i < 6; ++i) {
    const double h = std::sqrt(in.rate_covariance(i, i));
    if (!(h > 0.0)) continue;
    Eigen::Matrix<double, 6, 1> plus = rates, minus = rates;
    plus[i] += h;
    minus[i] -= h;
    jn.col(i) = (error(k.values, plus, in.encoder) - error(k.values, minus, in.encoder)) / (2.0 * h);
  }
  Eigen::Matrix<double, 4, 3> je = Eigen::Matrix<double, 4, 3>::Zero();
  if (in.encoder_resolution > 0.0) {
    const double h = in.encoder_resolution;
    for (int i = 0; i < 3; ++i) {
      StandAngles plus = in.encoder, minus = in.encoder;
      double* pp[3] = {&plus.azimuth, &plus.inclination, &plus.toolface};
      double* pm[3] = {&minus.azimuth, &minus.inclination, &minus.toolface};
      *pp[i] += h;
      *pm[i] -= h;
      je.col(i) = (error(k.values, rates, plus) - error(k.values, rates, minus)) / (2.0 * h);
    }
  }
  const Eigen::Matrix4d cov_calibration = jp * k.covariance * jp.transpose();
  const Eigen::Matrix4d cov = cov_calibration + jn * in.rate_covariance * jn.transpose() +
                              je * (in.encoder_resolution * in.encoder_resolution / 12.0) * je.transpose();

  const ToolAngles reference = stand_attitude(in.encoder, k.north_offset(), k.tilt_north(), k.tilt_east());
  const ToolAngles measured = in.measured ? *in.measured : measured_attitude(k.coefficients(), in.accel_rate, in.gyro_rate);
  const Eigen::Vector4d e = difference(measured, reference);
  const ToolAngles set{in.set.inclination, model::wrap_two_pi(in.set.azimuth), model::wrap_two_pi(in.set.toolface),
                       model::wrap_two_pi(in.set.azimuth + in.set.toolface)};
  // Where each angle is defined and judged: by the set inclination (docs/verification.md §Judging).
  const bool vertical = in.set.inclination < tol.near_vertical || in.set.inclination > units::kPi - tol.near_vertical;
  const bool azimuth_judged = in.set.inclination > tol.azimuth_judged_above && !vertical;

  StationCheck out;
  for (Angle a : kAngles) {
    const int i = static_cast<int>(a);
    AngleCheck& c = out.angles[static_cast<std::size_t>(i)];
    c.reported = a == Angle::Inclination || (vertical ? a == Angle::GyroToolface : a != Angle::GyroToolface);
    c.set = angle_of(set, a);
    c.reference = angle_of(reference, a);
    c.measured = angle_of(measured, a);
    c.error = e[i];
    c.expanded_uncertainty = 2.0 * std::sqrt(std::max(0.0, cov(i, i)));
    c.calibration_part = 2.0 * std::sqrt(std::max(0.0, cov_calibration(i, i)));
    c.normalised = c.expanded_uncertainty > 0.0 ? c.error / c.expanded_uncertainty : 0.0;
    if (a == Angle::Inclination) {
      c.spec = std::abs(c.error) <= tol.spec_inclination;
      c.target = std::abs(c.error) <= tol.target_inclination;
    } else if (a == Angle::Azimuth && azimuth_judged) {
      c.spec = std::abs(c.error) <= tol.spec_azimuth;
      c.target = std::abs(c.error) <= tol.target_azimuth;
    }
    if (c.spec && !*c.spec) out.spec_pass = false;
    if (c.target && !*c.target) out.target_pass = false;
  }
  return out;
}

Consistency normalised_consistency(const std::vector<double>& normalised) {
  Consistency c;
  c.count = normalised.size();
  for (double e : normalised) {
    c.beyond_one += std::abs(e) > 1.0;
    c.largest = std::max(c.largest, std::abs(e));
  }
  // The smallest k with P(Binomial(n, p) > k) ≤ 1 %, p = P(|z| > 2) for a normal z.
  const double p = std::erfc(2.0 / std::sqrt(2.0));
  const auto n = static_cast<double>(c.count);
  double cdf = 0.0;
  for (std::size_t k = 0; k <= c.count; ++k) {
    const double kk = static_cast<double>(k);
    cdf += std::exp(std::lgamma(n + 1.0) - std::lgamma(kk + 1.0) - std::lgamma(n - kk + 1.0) + kk * std::log(p) +
                    (n - kk) * std::log1p(-p));
    if (1.0 - cdf <= 0.01) {
      c.allowed = k;
      break;
    }
    c.allowed = k + 1;
  }
  c.consistent = c.beyond_one <= c.allowed && c.largest <= 2.0;
  return c;
}

Verdicts verdicts(const std::vector<StationCheck>& stations) {
  Verdicts v;
  std::vector<double> normalised;
  for (const StationCheck& s : stations) {
    v.specification = v.specification && s.spec_pass;
    v.target_tolerances = v.target_tolerances && s.target_pass;
    for (const AngleCheck& a : s.angles)
      if (a.reported) normalised.push_back(a.normalised);
  }
  v.consistency = normalised_consistency(normalised);
  return v;
}

}  // namespace fogcal::calib
