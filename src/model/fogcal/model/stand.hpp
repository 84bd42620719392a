#pragma once
// Stand geometry shared by the bench, the solvers and the simulator: the stand angles that put a
// body axis up on a 3-axis stand, and the fixture mount of a single-axis table (docs/model.md).

#include <Eigen/Core>

#include "fogcal/model/positions.hpp"

namespace fogcal::model {

/// Stand angles (inclination, toolface), rad, of a 3-axis stand that put `up` up.
struct StandPose {
  double inclination = 0.0;
  double toolface = 0.0;
};
StandPose stand_pose_for(UpAxis up);

/// The signed permutation matrix (body to table) of a fixture mounted with `up` up on a
/// single-axis table: the same attitude as the 3-axis stand's pose for `up`.
Eigen::Matrix3d fixture_mount_for(UpAxis up);

}  // namespace fogcal::model
