#pragma once
// The simulated probe's own attitude output, as its firmware computes it (docs/probe-protocol.md
// §Attitude frame): every data frame's raw counts corrected with the stored coefficient image at
// the frame's own gyro-block temperature (wire::coeff::at_temperature and apply, the reference of
// what firmware computes), averaged over a sliding window
// of frames at rest, turned into inclination, azimuth (gyrocompassing), high-side toolface and
// gyro toolface with the model's attitude functions (model::survey_from_sensors), and sent as
// an attitude frame after every data frame whose sequence number is one less than a multiple of
// the output rate (once per second).

#include <cstdint>
#include <deque>
#include <optional>

#include "fogcal/model/units.hpp"
#include "fogcal/wire/coefficient_image.hpp"
#include "fogcal/wire/probe_protocol.hpp"

namespace fogcal::sim {

class ProbeAttitude {
 public:
  /// The window: up to 120 s of frames at rest (docs/probe-protocol.md §Attitude frame says why).
  static constexpr double kWindowSeconds = 120.0;
  /// A frame whose corrected rate exceeds this (rad/s; 0.05 °/s) is motion: the window restarts.
  static constexpr double kRestRate = 0.05 * units::kDeg;
  /// Frames at rest after the last motion before the window starts again, in seconds.
  static constexpr double kHoldOffSeconds = 1.0;
  /// Below this inclination (or above 180° less it) azimuth and toolface are not defined, rad (1°).
  static constexpr double kNearVertical = 1.0 * units::kDeg;

  /// The coefficients applied from now on (none: frames say there is no valid file) and the output
  /// rate (the sample period and the window in frames). Restarts the window.
  void configure(const std::optional<wire::coeff::Correction>& correction, int output_rate_hz);

  /// One data frame as the probe made it (streamed or not); the attitude frame to send after it,
  /// once per second.
  std::optional<wire::probe::AttitudeFrame> add(const wire::probe::DataFrame& frame);

  /// The window's length in frames at the configured rate.
  std::size_t window_frames() const { return window_frames_; }

 private:
  struct Sample {
    std::array<double, 3> specific_force{}, rate{};
    bool outside_range = false;  // its temperature was outside the file's calibrated range
  };
  std::optional<wire::coeff::Correction> correction_;
  int rate_hz_ = 10;
  std::size_t window_frames_ = 1200, hold_off_frames_ = 10;
  std::deque<Sample> window_;
  std::size_t hold_ = 0;  // frames at rest still to skip after motion
  std::size_t outside_range_ = 0;  // samples of the window with outside_range
};

}  // namespace fogcal::sim
