#pragma once
// Rotations and the tool attitude (azimuth, inclination, toolface). See docs/conventions.md.
//
// All rot_* are active rotations of a vector by a right-handed angle about an axis.
// The body-to-NED matrix of a tool at azimuth A, inclination I and toolface T is
//     C_b^n = rot_z(A) · rot_y(I) · rot_z(T)
// (start aligned with NED: x north, y east, z down; turn about z by A, tilt the tool axis by I
// towards the azimuth, turn about the tool axis by T). At T = 0 the body x axis is the high side.

#include <Eigen/Core>

namespace fogcal::model {

Eigen::Matrix3d rot_x(double angle);
Eigen::Matrix3d rot_y(double angle);
Eigen::Matrix3d rot_z(double angle);
/// Rotation by the rotation vector `v` (axis · angle), Rodrigues' formula.
Eigen::Matrix3d rot_vec(const Eigen::Vector3d& v);

/// Angles of the tool in the drilling convention, rad.
struct ToolAttitude {
  double azimuth = 0.0;      // clockwise from north seen from above, [0, 2π)
  double inclination = 0.0;  // tool axis (body z, pointing downhole) from the downward vertical, [0, π]
  double toolface = 0.0;     // high-side toolface: from the high side to body x, right-handed about body z, [0, 2π)
};

/// C_b^n for the attitude.
Eigen::Matrix3d body_to_ned(const ToolAttitude& attitude);

/// Angles from C_b^n. Where the inclination is 0 or π the azimuth and toolface are not separable:
/// the function then puts the whole rotation about the vertical into the azimuth (toolface 0).
ToolAttitude attitude_from_matrix(const Eigen::Matrix3d& body_to_ned);

/// Gyro toolface, the angle from north to the body x axis seen along the vertical: A + T,
/// well defined at and near vertical (where the high-side toolface is not), [0, 2π).
/// Undefined only at inclination π.
double gyro_toolface(const Eigen::Matrix3d& body_to_ned);

/// Angle wrapped into [0, 2π).
double wrap_two_pi(double angle);
/// Angle wrapped into (−π, π].
double wrap_pi(double angle);

}  // namespace fogcal::model
