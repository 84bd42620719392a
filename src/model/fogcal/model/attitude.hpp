#pragma once
// Attitude of the tool from calibrated sensors: inclination and high-side toolface from the
// accelerometers, azimuth by gyrocompassing (earth rate seen by the gyros), gyro toolface near
// vertical. See docs/conventions.md for the angle definitions.

#include <Eigen/Core>

#include "fogcal/model/rotation.hpp"
#include "fogcal/model/sensor_model.hpp"

namespace fogcal::model {

struct Survey {
  double inclination = 0.0;      // rad, [0, π]
  double azimuth = 0.0;          // rad, [0, 2π); meaningless where the tool is vertical
  double toolface = 0.0;         // high-side toolface, rad, [0, 2π); meaningless where vertical
  double gyro_toolface = 0.0;    // A + T, rad, [0, 2π); meaningful near vertical
  Eigen::Matrix3d body_to_ned = Eigen::Matrix3d::Identity();
};

/// Inclination and high-side toolface from specific force alone: f_b = C_n^b (0, 0, −g).
/// inclination = atan2(√(fx² + fy²), −fz), toolface = atan2(−fy, fx).
double inclination_from_accel(const Eigen::Vector3d& specific_force);
double toolface_from_accel(const Eigen::Vector3d& specific_force);

/// Full static attitude by TRIAD from specific force and rate in the body frame (at rest, away
/// from the poles): down = −f/|f|, east ∝ down × ω, north = east × down.
Survey survey_from_sensors(const Eigen::Vector3d& specific_force, const Eigen::Vector3d& rate);

/// The ideal (error-free) sensor inputs of a tool at rest with the given body-to-NED matrix.

BodyMotion static_motion(const Eigen::Matrix3d& body_to_ned, const Eigen::Vector3d& specific_force_ned,
                         const Eigen::Vector3d& earth_rate_ned);

}  // namespace fogcal::model
