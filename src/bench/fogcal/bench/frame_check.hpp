#pragma once
// Checks that a CRC-valid data frame can be believed before it enters a point (docs/sequencer.md
// §Frames that are not believed): its status, counts within what the probe type can physically
// produce, and a probe time and sequence that follow the frame before. A CRC only says the bytes
// came through as sent; a probe (or a relay, or a converter) can send nonsense with a good CRC.

#include <array>
#include <cstdint>
#include <optional>
#include <string>

#include "fogcal/model/sensor_model.hpp"
#include "fogcal/wire/probe_protocol.hpp"

namespace fogcal::bench {

/// What the probe type can produce, in counts per frame; and what "at rest" means.
struct FrameLimits {
  double period_s = 0.1;            // the output sample period
  // Per probe axis x, y, z (the frame is in the probe frame, bench::to_probe_frame).
  std::array<double, 3> gyro_counts_max{};     // |counts| per frame above this are impossible (the type's limit)
  std::array<double, 3> accel_counts_max{};
  std::array<double, 3> rest_gyro_counts_max{};  // |counts| per frame above this on any gyro: the probe is turning
};

/// Limits from the probe type's nominal scales along the probe axes (counts/s per m/s², counts
/// per rad) and the physical limits of its sensors.
FrameLimits frame_limits(double period_s, const model::NominalScales& nominal, double gyro_limit_rad_per_s,
                         double accel_limit_m_per_s2, double rest_rate_rad_per_s);

/// Frame by frame, in order of arrival, within one acquisition window.
class FrameChecker {
 public:
  explicit FrameChecker(const FrameLimits& limits) : limits_(limits) {}
  /// Empty if `frame` can be believed after the frames checked before it; else why not, naming the
  /// frame by its sequence number ("frame 1234: gyro over-range (status 0x0001)").
  std::optional<std::string> check(const wire::probe::DataFrame& frame);
  /// Forget the previous frame (a new window).
  void reset() { have_previous_ = false; }

  /// Frames missing between the last two frames checked (a forward gap in the sequence).
  std::uint64_t missing() const { return missing_; }

  /// True if the gyros of `frame` show the probe turning (beyond the rest limit on any axis).
  bool turning(const wire::probe::DataFrame& frame) const;

 private:
  FrameLimits limits_;
  bool have_previous_ = false;
  std::uint32_t previous_sequence_ = 0;
  std::uint64_t previous_time_us_ = 0;
  std::uint64_t missing_ = 0;
};

}  // namespace fogcal::bench
