#pragma once
// The probe's sensor models (paper eqs 27-28) in matrix form, and the CoefficientSet that maps
// true specific force and rate to count rates and back. See docs/model.md.
//
//   accelerometer  n_a = k0 + diag(Ka) · Ua · f_b                  [counts/s]
//   gyro           n_g = diag(Kg) · (d0 + Dg · f_b + Ug · ω_b)     [counts/s]
//
// f_b: specific force in the body (combination) frame, m/s²; ω_b: angular rate, rad/s.
// Rows of Ua and Ug are unit vectors: the sensitive axis of each sensor in the body frame
// (the paper's direction cosines cos(j, X), cos(j, Y), cos(j, Z)).
//
// Written once, templated on the scalar (as Sophus and basalt-headers do): the forward model, the
// simulator (sim/world) and the full fit's cost (src/calib/full_fit_model.hpp, differentiated with
// ceres::Jet in the Ceres adapter only) all evaluate these functions. The double types keep
// their names: CoefficientSet is CoefficientSetT<double>, and so on.

#include <Eigen/Core>
#include <array>
#include <cmath>
#include <string>
#include <vector>

#include "fogcal/model/coefficient_layout.hpp"
#include "fogcal/model/units.hpp"

namespace fogcal::model {

template <class Scalar>
struct AccelerometerTriadT {
  Eigen::Vector3<Scalar> bias = Eigen::Vector3<Scalar>::Zero();      // k0, counts/s
  Eigen::Vector3<Scalar> scale = Eigen::Vector3<Scalar>::Ones();     // Ka, counts/s per m/s²
  Eigen::Matrix3<Scalar> axes = Eigen::Matrix3<Scalar>::Identity();  // Ua, rows are unit vectors

  /// The paper's K matrix: row j = Ka_j · (cos(j,X), cos(j,Y), cos(j,Z)).
  Eigen::Matrix3<Scalar> scale_matrix() const { return scale.asDiagonal() * axes; }

  /// The model: `bias_integral` + Ka ∘ (Ua · `force_integral`). With the bias and f_b: the count
  /// rates; over a window: the counts, from ∫k0 dt and ∫f_b dt.
  Eigen::Vector3<Scalar> counts(const Eigen::Vector3<Scalar>& bias_integral,
                                const Eigen::Vector3<Scalar>& force_integral) const {
    return bias_integral + scale.cwiseProduct(axes * force_integral);
  }
};

template <class Scalar>
struct GyroTriadT {
  Eigen::Vector3<Scalar> bias = Eigen::Vector3<Scalar>::Zero();           // d0, rad/s
  Eigen::Matrix3<Scalar> g_sensitivity = Eigen::Matrix3<Scalar>::Zero();  // Dg, rad/s per m/s² (row i: D_Xi, D_Yi, D_Zi)
  Eigen::Vector3<Scalar> scale = Eigen::Vector3<Scalar>::Ones();          // Kg, counts per rad
  Eigen::Matrix3<Scalar> axes = Eigen::Matrix3<Scalar>::Identity();       // Ug, rows are unit vectors

  /// S_g = diag(Kg) · Ug, counts per rad along body axes.
  Eigen::Matrix3<Scalar> scale_matrix() const { return scale.asDiagonal() * axes; }

  /// The model: Kg ∘ (`bias_integral` + Dg · `force_integral` + Ug · `angle_increment`). With the
  /// bias, f_b and ω_b: the count rates; over a window: the counts, from ∫d0 dt (which a drifting
  /// bias makes something other than d0·T), ∫f_b dt and ∫ω_b dt.
  Eigen::Vector3<Scalar> counts(const Eigen::Vector3<Scalar>& bias_integral, const Eigen::Vector3<Scalar>& force_integral,
                                const Eigen::Vector3<Scalar>& angle_increment) const {
    return scale.cwiseProduct(bias_integral + g_sensitivity * force_integral + axes * angle_increment);
  }
};

/// Count rates of the six sensors, counts/s (or, over a window, counts).
template <class Scalar>
struct CountRatesT {
  Eigen::Vector3<Scalar> accel = Eigen::Vector3<Scalar>::Zero();
  Eigen::Vector3<Scalar> gyro = Eigen::Vector3<Scalar>::Zero();
};

/// Physical quantities in the body frame.
template <class Scalar>
struct BodyMotionT {
  Eigen::Vector3<Scalar> specific_force = Eigen::Vector3<Scalar>::Zero();  // m/s²
  Eigen::Vector3<Scalar> rate = Eigen::Vector3<Scalar>::Zero();            // rad/s
};

/// The nominal scale factors of the probe type, one per probe axis x, y, z (of the sensor along
/// that axis, whichever channel of the data frame carries it: model::ProbeType), against which
/// scale errors are quoted in ppm. Positive: a channel's sign is in its mapping.
struct NominalScales {
  static constexpr double kSimulatedAccel = 1.0e5 / units::kStandardGravity;  // counts/s per m/s² (1e5 counts/s per g)
  static constexpr double kSimulatedGyro = 10.0 / units::kArcsec;             // counts per rad (10 counts per arcsec)
  Eigen::Vector3d accel = Eigen::Vector3d::Constant(kSimulatedAccel);  // counts/s per m/s², per axis
  Eigen::Vector3d gyro = Eigen::Vector3d::Constant(kSimulatedGyro);    // counts per rad, per axis
  bool operator==(const NominalScales& o) const { return accel == o.accel && gyro == o.gyro; }
};

/// Everything the probe needs to turn counts into physics.
template <class Scalar>
struct CoefficientSetT {
  AccelerometerTriadT<Scalar> accel;
  GyroTriadT<Scalar> gyro;
  NominalScales nominal;

  /// Forward model: what the sensors put out for the given true motion.
  CountRatesT<Scalar> count_rates(const BodyMotionT<Scalar>& motion) const {
    return {accel.counts(accel.bias, motion.specific_force),
            gyro.counts(gyro.bias, motion.specific_force, motion.rate)};
  }
  /// Forward model over a window of `duration` s in which the body saw ∫f_b dt = `force_integral`
  /// and turned by ∫ω_b dt = `angle_increment`: the counts accumulated.
  CountRatesT<Scalar> window_counts(const Eigen::Vector3<Scalar>& force_integral,
                                    const Eigen::Vector3<Scalar>& angle_increment, const Scalar& duration) const {
    return {accel.counts(accel.bias * duration, force_integral),
            gyro.counts(gyro.bias * duration, force_integral, angle_increment)};
  }
  /// Inverse model (what the probe applies): the motion that produced the given count rates.
  /// Defined for double only.
  BodyMotionT<Scalar> motion(const CountRatesT<Scalar>& rates) const;

  /// An ideal probe of the given nominal scales: no bias, no misalignment, nominal scale.
  static CoefficientSetT ideal(const NominalScales& nominal = {}) {
    CoefficientSetT c;
    c.nominal = nominal;
    c.accel.scale = nominal.accel.cast<Scalar>();
    c.gyro.scale = nominal.gyro.cast<Scalar>();
    return c;
  }
};

using AccelerometerTriad = AccelerometerTriadT<double>;
using GyroTriad = GyroTriadT<double>;
using CountRates = CountRatesT<double>;
using BodyMotion = BodyMotionT<double>;
using CoefficientSet = CoefficientSetT<double>;

template <>
BodyMotion CoefficientSet::motion(const CountRates& rates) const;

// ---------------------------------------------------------------------------------------------
// Engineering values: the coefficients as the 33 values of coefficient_layout.hpp.

/// Unit sensor axes from the misalignment block (arcsec, OffDiagonal order): row a has the
/// components sin(p_ab · 1″) off the diagonal and √(1 − Σ sin²) on it. A hemisphere chart of the
/// sphere, regular for misalignments below 90°; asin(U_ab)/1″ gives p_ab back.
template <class T>
Eigen::Matrix3<T> axes_from_misalignments(const T* arcsec) {
  using std::sin;
  using std::sqrt;
  Eigen::Matrix3<T> u;
  int n = 0;
  for (int a = 0; a < 3; ++a) {
    T off = T(0.0);
    for (int b = 0; b < 3; ++b)
      if (a != b) {
        u(a, b) = sin(arcsec[n++] * units::kArcsec);
        off += u(a, b) * u(a, b);
      }
    u(a, a) = sqrt(T(1.0) - off);
  }
  return u;
}

/// The coefficients from their engineering values (`values`: kCoefficientCount of them, in the
/// layout's order and units), for any scalar; the full fit evaluates its parameters with it.
template <class T>
CoefficientSetT<T> coefficients_from_values(const T* values, const NominalScales& nominal) {
  namespace b = coefficient_blocks;
  using namespace units;
  CoefficientSetT<T> c;
  c.nominal = nominal;
  for (int j = 0; j < 3; ++j) {
    c.accel.scale[j] = nominal.accel[j] * (T(1.0) + values[b::kAccelScaleError.offset + j] * kPpm);
    c.accel.bias[j] = values[b::kAccelBias.offset + j] * kMicroG * c.accel.scale[j];
    c.gyro.bias[j] = values[b::kGyroBias.offset + j] * kDegPerHour;
    c.gyro.scale[j] = nominal.gyro[j] * (T(1.0) + values[b::kGyroScaleError.offset + j] * kPpm);
  }
  c.accel.axes = axes_from_misalignments(values + b::kAccelMisalignment.offset);
  c.gyro.axes = axes_from_misalignments(values + b::kGyroMisalignment.offset);
  for (int i = 0; i < 3; ++i)
    for (int k = 0; k < 3; ++k)
      c.gyro.g_sensitivity(i, k) = values[b::kGyroGSensitivity.offset + 3 * i + k] * (kDegPerHour / kStandardGravity);
  return c;
}

/// The inverse of coefficients_from_values: the engineering values of `c`, in the layout's order.
/// Misalignment "s.a.misalign_b" is asin of the b-component of sensor a's unit axis: the small
/// angle by which the sensitive axis leans from body a towards body b.
std::array<double, kCoefficientCount> coefficient_values(const CoefficientSet& c);

/// One coefficient in engineering units, for reports and JSON.
struct EngineeringValue {
  std::string name;  // e.g. "accel.x.bias", "gyro.y.g_sens_z"
  std::string unit;  // e.g. "ug", "ppm", "arcsec", "deg_per_h", "deg_per_h_per_g"
  double value = 0.0;
};

/// The coefficients in engineering units, named, in the layout's fixed order (33 values):
///   accel.{x,y,z}.bias [ug], accel.{x,y,z}.scale_error [ppm],
///   accel.{x,y,z}.misalign_{other} [arcsec], gyro.{x,y,z}.bias [deg_per_h],
///   gyro.{x,y,z}.g_sens_{x,y,z} [deg_per_h_per_g], gyro.{x,y,z}.scale_error [ppm],
///   gyro.{x,y,z}.misalign_{other} [arcsec].
std::vector<EngineeringValue> engineering_values(const CoefficientSet& c);

/// Inverse of engineering_values: the names and units must be the layout's, in its order (the row
/// axes are rebuilt as unit vectors from their two misalignment components). Used by files and tests.
CoefficientSet from_engineering_values(const std::vector<EngineeringValue>& values,
                                       const NominalScales& nominal = {});

}  // namespace fogcal::model
