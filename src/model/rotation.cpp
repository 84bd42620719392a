#include "fogcal/model/rotation.hpp"

#include <Eigen/Geometry>
#include <cmath>
#include <numbers>

namespace fogcal::model {

Eigen::Matrix3d rot_x(double a) {
  const double c = std::cos(a), s = std::sin(a);
  Eigen::Matrix3d r;
  r << 1, 0, 0, 0, c, -s, 0, s, c;
  return r;
}

Eigen::Matrix3d rot_y(double a) {
  const double c = std::cos(a), s = std::sin(a);
  Eigen::Matrix3d r;
  r << c, 0, s, 0, 1, 0, -s, 0, c;
  return r;
}

Eigen::Matrix3d rot_z(double a) {
  const double c = std::cos(a), s = std::sin(a);
  Eigen::Matrix3d r;
  r << c, -s, 0, s, c, 0, 0, 0, 1;
  return r;
}

Eigen::Matrix3d rot_vec(const Eigen::Vector3d& v) {
  const double angle = v.norm();
  if (angle == 0.0) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(angle, v / angle).toRotationMatrix();
}

double wrap_two_pi(double a) {
  constexpr double two_pi = 2.0 * std::numbers::pi;
  double w = std::fmod(a, two_pi);
  if (w < 0.0) w += two_pi;
  if (w >= two_pi) w -= two_pi;
  return w;
}

double wrap_pi(double a) {
  double w = wrap_two_pi(a);
  if (w > std::numbers::pi) w -= 2.0 * std::numbers::pi;
  return w;
}

Eigen::Matrix3d body_to_ned(const ToolAttitude& t) {
  return rot_z(t.azimuth) * rot_y(t.inclination) * rot_z(t.toolface);
}

double gyro_toolface(const Eigen::Matrix3d& c) {
  // For C = Rz(A) Ry(I) Rz(T): C21 − C12 = (1 + cos I) sin(A + T), C11 + C22 = (1 + cos I) cos(A + T).
  return wrap_two_pi(std::atan2(c(1, 0) - c(0, 1), c(0, 0) + c(1, 1)));
}

ToolAttitude attitude_from_matrix(const Eigen::Matrix3d& c) {
  ToolAttitude t;
  const double s = std::hypot(c(0, 2), c(1, 2));  // sin I ≥ 0
  t.inclination = std::atan2(s, c(2, 2));
  if (s > 1e-12) {
    t.azimuth = wrap_two_pi(std::atan2(c(1, 2), c(0, 2)));
    t.toolface = wrap_two_pi(std::atan2(c(2, 1), -c(2, 0)));
  } else if (c(2, 2) > 0.0) {  // vertical, pointing down: C ≈ Rz(A + T)
    t.azimuth = gyro_toolface(c);
    t.toolface = 0.0;
  } else {  // pointing up: C ≈ Rz(A) Ry(π) Rz(T); C21 + C12 = −2 sin(A − T), C11 − C22 = −2 cos(A − T)
    t.azimuth = wrap_two_pi(std::atan2(-(c(1, 0) + c(0, 1)), -(c(0, 0) - c(1, 1))));
    t.toolface = 0.0;
  }
  return t;
}

}  // namespace fogcal::model
