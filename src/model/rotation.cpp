#include "fogcal/model/rotation.hpp"

#include <cmath>

#include "fogcal/model/units.hpp"

namespace fogcal::model {

double wrap_two_pi(double a) {
  constexpr double two_pi = 2.0 * units::kPi;
  double w = std::fmod(a, two_pi);
  if (w < 0.0) w += two_pi;
  if (w >= two_pi) w -= two_pi;
  return w;
}

double wrap_pi(double a) {
  double w = wrap_two_pi(a);
  if (w > units::kPi) w -= 2.0 * units::kPi;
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
