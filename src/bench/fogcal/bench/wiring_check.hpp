#pragma once
// The signs a wrong wiring flips, checked while a run is acquired (docs/sequencer.md §Wiring):
// an azimuth turn against the probe's gyros, the earth rate in a position's headings against the
// stand's sense of rotation, and an axis's raw encoder counts against its position. A bench that
// fails one is held, not calibrated: its data would solve to a plausible-looking wrong result.

#include <optional>
#include <string>
#include <vector>

#include "fogcal/calib/observations.hpp"
#include "fogcal/model/positions.hpp"
#include "fogcal/model/probe_type.hpp"

namespace fogcal::bench {

/// The sense in which the earth rate turns, in the probe's gyros, across a position's headings,
/// against the sense of the stand's azimuth: +1 as fogcal's conventions have it (a positive
/// azimuth turn rotates the body by −angle about its up axis, so a fixed vector turns by +angle
/// about up in body axes), −1 the other way, nullopt if the points cannot tell (no two pairs of
/// opposite headings a quarter turn apart, or an earth rate not above the noise: near a pole).
/// `points` are the static points of one position (`up`); bias and g-sensitivity cancel in the
/// difference of opposite headings.
std::optional<int> earth_rate_sense(const std::vector<calib::StaticPoint>& points, model::UpAxis up);

/// Empty if the turn's gyros agree with the stand's angle and the position's up axis within
/// `scale_tolerance` (a fraction of the angle); else what is wrong and its likely cause, naming
/// the axis and the gyro channel. `same_position` are the static points already acquired in the
/// turn's position (for earth_rate_sense, which tells a reversed stand from a reversed gyro).
/// The turn is in the probe frame; `type` gives the nominal gyro scales and names the frame's
/// channel behind a probe axis.
std::optional<std::string> check_turn_wiring(const calib::RateTurn& turn, const model::ProbeType& type,
                                             const std::vector<calib::StaticPoint>& same_position,
                                             double scale_tolerance);

/// Empty unless stand axis `axis`'s raw encoder counts moved against (or far from) its position:
/// `position_change` the change of its position, `counts_change` that of its raw counts as an
/// angle (counts / counts per revolution · 2π), both rad over the same move. Moves below 1° are
/// not judged.
std::optional<std::string> check_encoder_direction(int axis, double position_change, double counts_change);

}  // namespace fogcal::bench
