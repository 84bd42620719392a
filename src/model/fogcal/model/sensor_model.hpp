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

#include <Eigen/Core>
#include <string>
#include <vector>

namespace fogcal::model {

struct AccelerometerTriad {
  Eigen::Vector3d bias = Eigen::Vector3d::Zero();            // k0, counts/s
  Eigen::Vector3d scale = Eigen::Vector3d::Ones();           // Ka, counts/s per m/s²
  Eigen::Matrix3d axes = Eigen::Matrix3d::Identity();        // Ua, rows are unit vectors

  /// The paper's K matrix: row j = Ka_j · (cos(j,X), cos(j,Y), cos(j,Z)).
  Eigen::Matrix3d scale_matrix() const { return scale.asDiagonal() * axes; }
};

struct GyroTriad {
  Eigen::Vector3d bias = Eigen::Vector3d::Zero();            // d0, rad/s
  Eigen::Matrix3d g_sensitivity = Eigen::Matrix3d::Zero();   // Dg, rad/s per m/s² (row i: D_Xi, D_Yi, D_Zi)
  Eigen::Vector3d scale = Eigen::Vector3d::Ones();           // Kg, counts per rad
  Eigen::Matrix3d axes = Eigen::Matrix3d::Identity();        // Ug, rows are unit vectors

  /// S_g = diag(Kg) · Ug, counts per rad along body axes.
  Eigen::Matrix3d scale_matrix() const { return scale.asDiagonal() * axes; }
};

/// Count rates of the six sensors, counts/s.
struct CountRates {
  Eigen::Vector3d accel = Eigen::Vector3d::Zero();
  Eigen::Vector3d gyro = Eigen::Vector3d::Zero();
};

/// Physical quantities in the body frame.
struct BodyMotion {
  Eigen::Vector3d specific_force = Eigen::Vector3d::Zero();  // m/s²
  Eigen::Vector3d rate = Eigen::Vector3d::Zero();            // rad/s
};

/// The nominal scale factors of the probe type, against which scale errors are quoted in ppm.
struct NominalScales {
  double accel = 1.0e5 / 9.80665;     // counts/s per m/s² (1e5 counts/s per g)
  double gyro = 10.0 / 4.84813681109536e-6;  // counts per rad (10 counts per arcsec)
};

/// Everything the probe needs to turn counts into physics.
struct CoefficientSet {
  AccelerometerTriad accel;
  GyroTriad gyro;
  NominalScales nominal;

  /// Forward model: what the sensors put out for the given true motion.
  CountRates count_rates(const BodyMotion& motion) const;
  /// Inverse model (what the probe applies): the motion that produced the given count rates.
  BodyMotion motion(const CountRates& rates) const;

  /// An ideal probe of the given nominal scales: no bias, no misalignment, nominal scale.
  static CoefficientSet ideal(const NominalScales& nominal = {});
};

/// One coefficient in engineering units, for reports and JSON.
struct EngineeringValue {
  std::string name;  // e.g. "accel.x.bias", "gyro.y.g_sens_z"
  std::string unit;  // e.g. "ug", "ppm", "arcsec", "deg_per_h", "deg_per_h_per_g"
  double value = 0.0;
};

/// The coefficients in engineering units, in a fixed order (33 values):
///   accel.{x,y,z}.bias [ug], accel.{x,y,z}.scale_error [ppm],
///   accel.{x,y,z}.misalign_{other} [arcsec], gyro.{x,y,z}.bias [deg_per_h],
///   gyro.{x,y,z}.g_sens_{x,y,z} [deg_per_h_per_g], gyro.{x,y,z}.scale_error [ppm],
///   gyro.{x,y,z}.misalign_{other} [arcsec].
/// Misalignment "s.a.misalign_b" is asin of the b-component of sensor a's unit axis:
/// the small angle by which the sensitive axis leans from body a towards body b.
std::vector<EngineeringValue> engineering_values(const CoefficientSet& c);

/// Inverse of engineering_values for the same order and units (the row axes are rebuilt as unit
/// vectors from their two misalignment components). Used by files and tests.
CoefficientSet from_engineering_values(const std::vector<EngineeringValue>& values,
                                       const NominalScales& nominal = {});

}  // namespace fogcal::model
