#include "fogcal/model/attitude.hpp"

#include <Eigen/Geometry>
#include <cmath>

#include "fogcal/model/sensor_model.hpp"

namespace fogcal::model {

double inclination_from_accel(const Eigen::Vector3d& f) { return std::atan2(std::hypot(f.x(), f.y()), -f.z()); }

double toolface_from_accel(const Eigen::Vector3d& f) { return wrap_two_pi(std::atan2(-f.y(), f.x())); }

Survey survey_from_sensors(const Eigen::Vector3d& f, const Eigen::Vector3d& w) {
  const Eigen::Vector3d down = -f.normalized();
  const Eigen::Vector3d east = down.cross(w).normalized();
  const Eigen::Vector3d north = east.cross(down);
  Survey s;
  // Rows of C_b^n are the NED axes expressed in the body frame.
  s.body_to_ned.row(0) = north.transpose();
  s.body_to_ned.row(1) = east.transpose();
  s.body_to_ned.row(2) = down.transpose();
  const ToolAttitude a = attitude_from_matrix(s.body_to_ned);
  s.inclination = a.inclination;
  s.azimuth = a.azimuth;
  s.toolface = a.toolface;
  s.gyro_toolface = gyro_toolface(s.body_to_ned);
  return s;
}

BodyMotion static_motion(const Eigen::Matrix3d& c_bn, const Eigen::Vector3d& f_n, const Eigen::Vector3d& w_n) {
  return {c_bn.transpose() * f_n, c_bn.transpose() * w_n};
}

}  // namespace fogcal::model
