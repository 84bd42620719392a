#pragma once
// The stand time of a plan, before the stand is booked (docs/plan-design.md §Stand time): the
// moves from each axis's profile, the stand's in-position settle, the hand flips of a single-axis
// table, the orientation checks, the plan's settles, dwells and turn windows, step by step as the
// sequencer (docs/sequencer.md) executes them. Pure time arithmetic: no I/O; the bench file gives
// the model (bench::stand_time_model).

#include <array>
#include <cstddef>

#include "fogcal/calib/plan.hpp"

namespace fogcal::calib {

/// Duration (s) of a trapezoidal move of `distance` (rad, either sign) at peak `rate` (rad/s) and
/// `accel` (rad/s²): the stand's position profile, and the motion of a plan's turn.
double profile_duration(double distance, double rate, double accel);

/// The profile an axis moves at when the sequencer moves it between points (the stand's own: a
/// move commands velocity and acceleration 0, "the axis maximum", docs/turntable-modbus.md).
struct AxisProfile {
  double rate = 0.0;   // rad/s
  double accel = 0.0;  // rad/s²
};

struct StandTimeModel {
  int axes = 3;                          // 1: a table, the fixture flipped by hand; 3: a full stand
  std::array<AxisProfile, 3> axis{};     // azimuth, inclination, toolface
  double in_position_settle = 0.0;       // s the stand holds inside its window before "in position"
  double reply_latency = 0.0;            // s from "in position" to the sequencer seeing it (half a poll)
  double flip = 0.0;                     // s an operator takes for one hand flip (single-axis table)
  double flip_rest = 1.0;                // s after the operator's answer before the check (sequencer's)
  std::size_t check_frames = 10;         // frames of the orientation check (SequencerOptions)
  double turn_slack = 2.0;               // s a turn's window has beyond its profile and margins
  double sample_period = 0.1;            // s, one probe frame (1 / the plan's sample_rate_hz)
};

/// A plan's predicted stand time, s of probe time, from the first frame of its first step to the
/// last frame of its last, by what it is spent on.
struct StandTime {
  double moves = 0.0;    // axes moving, the stand's settle into its window and the reply's latency
  double flips = 0.0;    // operator's hand flips and the rest after them
  double checks = 0.0;   // orientation checks beyond the plan's settle
  double settles = 0.0;  // the plan's settle_s and the wait for a whole frame
  double dwells = 0.0;   // static points', records' and stations' frames
  double turns = 0.0;    // turn windows (margins, motion, slack)
  std::size_t flip_count = 0;
  double total() const { return moves + flips + checks + settles + dwells + turns; }
};

/// Steps through `plan` as the sequencer does, from a homed stand (every axis at 0).
StandTime predict_stand_time(const Plan& plan, const StandTimeModel& model);

}  // namespace fogcal::calib
