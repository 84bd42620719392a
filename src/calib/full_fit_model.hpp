#pragma once
// Internal to the full fit: the prediction of every observation as a function of the parameter
// vector, templated on the scalar so that the Ceres adapter can differentiate it with Jets.
// No Ceres here. The sensor model, the coefficients' units and the rotations are src/model's
// (sensor_model.hpp, rotation.hpp); this file adds the stand and each observation's geometry.
// The parameter layout is fit_blocks in fogcal/calib/full_fit.hpp. docs/model.md §Full fit.

#include <Eigen/Core>
#include <cmath>
#include <string>
#include <vector>

#include "fogcal/calib/full_fit.hpp"
#include "fogcal/model/rotation.hpp"
#include "fogcal/model/sensor_model.hpp"
#include "fogcal/model/units.hpp"

namespace fogcal::calib::detail {

constexpr int kParameters = fit_blocks::kTiltEast.end();             // 36
constexpr int kMaxParameters = fit_blocks::kBiasDrift.end();         // 39, with the bias drift
constexpr int kMaxJointParameters = kMaxParameters + kMaxTemperatureTerms;  // 75, with temperature terms
static_assert(fit_blocks::kNorthOffset.offset == model::kCoefficientCount);

/// The joint fit's temperature terms are estimated as a_k · s^k, the term's contribution at
/// s = 10 °C from the reference, so that the powers of (T − T0)/s stay near 1 over the working
/// range and the Jacobian's columns of a polynomial are of one size (a_3 in unit/°C³ would be
/// multiplied by 60³ at 85 °C and ceres::Covariance would find the problem near rank deficient).
/// Reported in unit/°C^k (FitModel::to_units).
inline constexpr double kTemperatureScale = 10.0;  // °C

/// One temperature polynomial in the parameter vector: a_1·s … a_degree·s^degree of `coefficient`
/// at parameters [offset, offset + degree).
struct TemperatureSlot {
  int coefficient = 0;
  int degree = 0;
  int offset = 0;
};

struct PreparedPoint {
  Eigen::Matrix3d table_to_body;  // (body_to_table)ᵀ
  double azimuth = 0.0;           // encoder, rad
  double mid_time = 0.0;          // s, window middle
  double temperature_offset = 0.0;  // T − T0, °C (with temperature slots)
};

struct PreparedTurn {
  Eigen::Matrix3d table_to_body;
  double cos_integral = 0.0, sin_integral = 0.0;  // ∫cos a(t) dt, ∫sin a(t) dt over the window
  double duration = 0.0;
  double time_integral = 0.0;  // ∫ t dt over the window, absolute time
  double angle = 0.0;          // encoder angle turned, rad
  double temperature_offset = 0.0;  // T − T0, °C (with temperature slots)
};

struct FitModel {
  Eigen::Vector3d specific_force_ned = Eigen::Vector3d::Zero();
  Eigen::Vector3d earth_rate_ned = Eigen::Vector3d::Zero();
  model::NominalScales nominal;
  std::vector<PreparedPoint> points;
  std::vector<PreparedTurn> turns;
  bool bias_drift = false;
  std::vector<TemperatureSlot> temperature;  // the joint fit over temperature
  int parameters = kParameters;  // kParameters, + 3 with the bias drift, + the temperature terms
  std::vector<std::string> names, units;  // of the parameters
  /// Factor from each parameter to its value in `units` (1, except 1/s^k for temperature terms).
  Eigen::VectorXd to_units;

  int residuals() const { return 6 * static_cast<int>(points.size() + turns.size()); }

  /// The observation vector (observation_vector() layout) the parameters predict.
  template <class T>
  void predict(const T* p, T* out) const;

  /// The coefficients at an observation `dt` °C from the reference temperature.
  template <class T>
  model::CoefficientSetT<T> coefficients_at(const T* p, double dt) const {
    if (temperature.empty()) return model::coefficients_from_values(p, nominal);
    T values[model::kCoefficientCount];
    for (int k = 0; k < model::kCoefficientCount; ++k) values[k] = p[k];
    for (const TemperatureSlot& s : temperature)
      values[s.coefficient] += model::temperature_offset(p + s.offset, s.degree, dt / kTemperatureScale);
    return model::coefficients_from_values(values, nominal);
  }
};

template <class T>
using Mat3 = Eigen::Matrix3<T>;
template <class T>
using Vec3 = Eigen::Vector3<T>;

template <class T>
void FitModel::predict(const T* p, T* out) const {
  using std::cos;
  using std::sin;
  using namespace units;
  namespace fb = fit_blocks;
  const bool thermal = !temperature.empty();
  const model::CoefficientSetT<T> c_reference = coefficients_at(p, 0.0);
  model::CoefficientSetT<T> c_here;  // at an observation's own temperature
  const bool drifting = bias_drift;
  Vec3<T> drift = Vec3<T>::Zero();  // rad/s²
  if (drifting)
    for (int j = 0; j < 3; ++j) drift[j] = p[fb::kBiasDrift.offset + j] * (kDegPerHour / kHour);
  const T psi = p[fb::kNorthOffset.offset] * kDeg;
  const T cpsi = cos(psi), spsi = sin(psi);
  // The stand: C_b^n = Tilt · Rz(ψ0 + A) · B (model/stand.hpp), Tilt the rotation by the vector
  // (tilt_north, tilt_east, 0). Gravity and earth rate in the level table frame, Tiltᵀ f_n, Tiltᵀ ω_n:
  const Mat3<T> tilt_t =
      model::rot_vec(Vec3<T>(p[fb::kTiltNorth.offset] * kArcmin, p[fb::kTiltEast.offset] * kArcmin, T(0.0))).transpose();
  const Vec3<T> f_level = tilt_t * specific_force_ned.cast<T>();
  const Vec3<T> w_level = tilt_t * earth_rate_ned.cast<T>();

  T* o = out;
  for (const PreparedPoint& pt : points) {
    const model::CoefficientSetT<T>& c = thermal ? (c_here = coefficients_at(p, pt.temperature_offset)) : c_reference;
    // Rz(ψ0 + A) by the angle-addition formulas: A is data, so no trigonometry of a parameter per point.
    const T ca = cpsi * cos(pt.azimuth) - spsi * sin(pt.azimuth);
    const T sa = spsi * cos(pt.azimuth) + cpsi * sin(pt.azimuth);
    const Mat3<T> tb = pt.table_to_body.cast<T>();
    const Vec3<T> f_b = tb * model::inverse_rot_z(ca, sa, f_level), w_b = tb * model::inverse_rot_z(ca, sa, w_level);
    const Vec3<T> accel = c.accel.counts(c.accel.bias, f_b);
    const Vec3<T> gyro = drifting ? c.gyro.counts(c.gyro.bias + drift * pt.mid_time, f_b, w_b)
                                  : c.gyro.counts(c.gyro.bias, f_b, w_b);
    for (int j = 0; j < 3; ++j) o[j] = accel[j];
    for (int j = 0; j < 3; ++j) o[3 + j] = gyro[j];
    o += 6;
  }
  for (const PreparedTurn& tn : turns) {
    const model::CoefficientSetT<T>& c = thermal ? (c_here = coefficients_at(p, tn.temperature_offset)) : c_reference;
    // ∫ Rz(ψ0 + a(t))ᵀ dt, entry by entry, from ∫cos(ψ0 + a) dt = ic and ∫sin(ψ0 + a) dt = is (its
    // z entry integrates to the window's duration).
    const T ic = cpsi * tn.cos_integral - spsi * tn.sin_integral;
    const T is = spsi * tn.cos_integral + cpsi * tn.sin_integral;
    auto integrated = [&](const Vec3<T>& v) {
      Vec3<T> r = model::inverse_rot_z(ic, is, v);
      r[2] *= tn.duration;
      return r;
    };
    const Mat3<T> tb = tn.table_to_body.cast<T>();
    const Vec3<T> force = tb * integrated(f_level);  // ∫ f_b dt
    // ∫ ω_b dt: the earth rate seen by the turning body, and the turn about the table's axis.
    const Vec3<T> rate = tb * integrated(w_level) + (tn.angle * tn.table_to_body.col(2)).cast<T>();
    const Vec3<T> gyro = drifting ? c.gyro.counts(c.gyro.bias * tn.duration + drift * tn.time_integral, force, rate)
                                  : c.gyro.counts(c.gyro.bias * tn.duration, force, rate);
    const Vec3<T> accel = c.accel.counts(c.accel.bias * tn.duration, force);
    for (int j = 0; j < 3; ++j) o[j] = gyro[j];
    for (int j = 0; j < 3; ++j) o[3 + j] = accel[j];
    o += 6;
  }
}

}  // namespace fogcal::calib::detail
