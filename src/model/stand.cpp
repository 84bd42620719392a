#include "fogcal/model/stand.hpp"

#include <numbers>

#include "fogcal/model/rotation.hpp"

namespace fogcal::model {

StandPose stand_pose_for(UpAxis up) {
  constexpr double kPi = std::numbers::pi;
  switch (up) {
    case UpAxis::PlusX: return {kPi / 2, 0.0};
    case UpAxis::MinusX: return {kPi / 2, kPi};
    case UpAxis::PlusY: return {kPi / 2, 1.5 * kPi};
    case UpAxis::MinusY: return {kPi / 2, kPi / 2};
    case UpAxis::PlusZ: return {kPi, 0.0};
    case UpAxis::MinusZ: return {0.0, 0.0};
  }
  return {};
}

Eigen::Matrix3d fixture_mount_for(UpAxis up) {
  const StandPose p = stand_pose_for(up);
  return (rot_y(p.inclination) * rot_z(p.toolface)).array().round().matrix();
}

}  // namespace fogcal::model
