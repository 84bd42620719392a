#pragma once
// Geometry of the calibration stand (docs/model.md §Stand geometry): the body-to-NED matrix of a
// probe on the stand from the encoder angles, the stand's tilt and its heading offset from north.
//
//     C_b^n = Tilt · Rz(north_offset + azimuth) · Ry(inclination) · Rz(toolface) · Mount
//
// Mount is the fixture's body-to-stand matrix: the identity on a 3-axis stand (the encoders pose
// the probe), the signed permutation fixture_mount_for(up) on a single-axis table (hand flips).
// The body frame is defined by the fixture: Mount is nominal by definition (a gauge, see
// docs/model.md §Full fit).

#include <Eigen/Core>

#include "fogcal/model/positions.hpp"

namespace fogcal::model {

/// Stand angles (inclination, toolface) of a 3-axis stand that put `up` up.
struct StandPose {
  double inclination = 0.0;
  double toolface = 0.0;
};
StandPose stand_pose_for(UpAxis up);

/// The toolface turns freely: the angle equivalent to `toolface` (rad) nearest to `here`, within
/// one turn of zero (least motion, no cable wind-up). The sequencer moves the toolface there.
double nearest_toolface(double here, double toolface);

/// Signed permutation matrix (body to table) of a fixture mounted with `up` up on a single-axis table.
Eigen::Matrix3d fixture_mount_for(UpAxis up);

/// Body to the table frame (the frame the azimuth axis turns): Ry(inclination) · Rz(toolface) · mount.
Eigen::Matrix3d body_to_table(double inclination, double toolface, const Eigen::Matrix3d& mount);

/// Table-level to NED tilt: a rotation by `tilt` (rad) about the horizontal axis that makes the
/// table's axis lean towards azimuth `direction`: rot_vec(tilt · (−sin ψ, cos ψ, 0)).
Eigen::Matrix3d stand_tilt(double tilt, double direction);

}  // namespace fogcal::model
