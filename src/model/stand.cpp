#include "fogcal/model/stand.hpp"

#include <cmath>

#include "fogcal/model/rotation.hpp"
#include "fogcal/model/units.hpp"

namespace fogcal::model {

StandPose stand_pose_for(UpAxis up) {
  constexpr double pi = units::kPi;
  switch (up) {
    case UpAxis::PlusX: return {pi / 2, 0.0};
    case UpAxis::MinusX: return {pi / 2, pi};
    case UpAxis::PlusY: return {pi / 2, 1.5 * pi};
    case UpAxis::MinusY: return {pi / 2, pi / 2};
    case UpAxis::PlusZ: return {pi, 0.0};
    case UpAxis::MinusZ: return {0.0, 0.0};
  }
  return {};
}

double nearest_toolface(double here, double toolface) {
  constexpr double turn = 2.0 * units::kPi;
  double t = toolface + turn * std::round((here - toolface) / turn);
  if (t > turn) t -= turn;
  if (t < -turn) t += turn;
  return t;
}

Eigen::Matrix3d fixture_mount_for(UpAxis up) {
  const StandPose p = stand_pose_for(up);
  return (rot_y(p.inclination) * rot_z(p.toolface)).array().round().matrix();
}

Eigen::Matrix3d body_to_table(double inclination, double toolface, const Eigen::Matrix3d& mount) {
  return rot_y(inclination) * rot_z(toolface) * mount;
}

Eigen::Matrix3d stand_tilt(double tilt, double direction) {
  return rot_vec(tilt * Eigen::Vector3d(-std::sin(direction), std::cos(direction), 0.0));
}

}  // namespace fogcal::model
