#pragma once
// Rotations and the tool attitude (azimuth, inclination, toolface). See docs/conventions.md.
//
// All rot_* are active rotations of a vector by a right-handed angle about an axis.
// The body-to-NED matrix of a tool at azimuth A, inclination I and toolface T is
//     C_b^n = rot_z(A) · rot_y(I) · rot_z(T)
// (start aligned with NED: x north, y east, z down; turn about z by A, tilt the tool axis by I
// towards the azimuth, turn about the tool axis by T). At T = 0 the body x axis is the high side.
//
// The rotations are templated on the scalar so that the full fit's Ceres adapter can
// differentiate them (with ceres::Jet); everywhere else they are used with double.

#include <Eigen/Core>
#include <cmath>

namespace fogcal::model {

/// Rotation about coordinate axis `axis` (0 x, 1 y, 2 z) whose angle has cosine `c` and sine `s`.
template <class T>
Eigen::Matrix3<T> rot_axis(int axis, const T& c, const T& s) {
  const int i = (axis + 1) % 3, j = (axis + 2) % 3;
  Eigen::Matrix3<T> r = Eigen::Matrix3<T>::Identity();
  r(i, i) = c;
  r(i, j) = -s;
  r(j, i) = s;
  r(j, j) = c;
  return r;
}

template <class T>
Eigen::Matrix3<T> rot_x(const T& angle) {
  using std::cos, std::sin;
  return rot_axis<T>(0, cos(angle), sin(angle));
}

template <class T>
Eigen::Matrix3<T> rot_y(const T& angle) {
  using std::cos, std::sin;
  return rot_axis<T>(1, cos(angle), sin(angle));
}

template <class T>
Eigen::Matrix3<T> rot_z(const T& angle) {
  using std::cos, std::sin;
  return rot_axis<T>(2, cos(angle), sin(angle));
}

/// Rz(θ)⁻¹ · v = Rz(θ)ᵀ · v for cos θ = `c`, sin θ = `s`, without forming the matrix.
template <class T>
Eigen::Vector3<T> inverse_rot_z(const T& c, const T& s, const Eigen::Vector3<T>& v) {
  return {c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2]};
}

/// Rotation by the rotation vector `v` (axis · angle), Rodrigues' formula
/// R = I + (sin θ/θ) K + ((1 − cos θ)/θ²) K², K = [v]×. Below θ² = 1e-4 both factors come from
/// their series (truncation < 1e-22), so that R and its derivatives are regular at θ = 0.
template <class Derived>
Eigen::Matrix3<typename Derived::Scalar> rot_vec(const Eigen::MatrixBase<Derived>& v) {
  using std::cos;
  using std::sin;
  using std::sqrt;
  using T = typename Derived::Scalar;
  EIGEN_STATIC_ASSERT_VECTOR_SPECIFIC_SIZE(Derived, 3)
  const T t2 = v.squaredNorm();
  T a, b;  // sin θ/θ, (1 − cos θ)/θ²
  if (t2 < T(1e-4)) {
    a = T(1.0) - t2 / 6.0 + t2 * t2 / 120.0 - t2 * t2 * t2 / 5040.0;
    b = T(0.5) - t2 / 24.0 + t2 * t2 / 720.0 - t2 * t2 * t2 / 40320.0;
  } else {
    const T t = sqrt(t2);
    a = sin(t) / t;
    b = (T(1.0) - cos(t)) / t2;
  }
  Eigen::Matrix3<T> k;
  k << T(0.0), -v.z(), v.y(), v.z(), T(0.0), -v.x(), -v.y(), v.x(), T(0.0);
  Eigen::Matrix3<T> r = Eigen::Matrix3<T>::Identity();
  r += a * k + b * (k * k);
  return r;
}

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
