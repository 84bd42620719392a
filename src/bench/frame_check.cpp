#include "fogcal/bench/frame_check.hpp"

#include <cmath>
#include <cstdio>

namespace fogcal::bench {

namespace {

namespace st = wire::probe::data_status;
constexpr std::uint16_t kKnownStatus = st::kGyroOverrange | st::kAccelOverrange | st::kCoefficientsInvalid;

std::string hex4(std::uint16_t v) {
  char b[8];
  std::snprintf(b, sizeof b, "0x%04X", v);
  return b;
}

std::string frame_name(const wire::probe::DataFrame& f) { return "frame " + std::to_string(f.sequence); }

}  // namespace

FrameLimits frame_limits(double period_s, const model::NominalScales& nominal, double gyro_limit_rad_per_s,
                         double accel_limit_m_per_s2, double rest_rate_rad_per_s) {
  FrameLimits l;
  l.period_s = period_s;
  for (std::size_t i = 0; i < 3; ++i) {
    const auto a = static_cast<Eigen::Index>(i);
    l.gyro_counts_max[i] = gyro_limit_rad_per_s * nominal.gyro[a] * period_s;
    l.accel_counts_max[i] = accel_limit_m_per_s2 * nominal.accel[a] * period_s;
    l.rest_gyro_counts_max[i] = rest_rate_rad_per_s * nominal.gyro[a] * period_s;
  }
  return l;
}

std::optional<std::string> FrameChecker::check(const wire::probe::DataFrame& f) {
  missing_ = 0;
  // Status: the over-range bits say the counts are clipped. "Coefficients invalid" says the probe's
  // own corrected output cannot be trusted, which does not concern its raw counts (a probe being
  // calibrated has no valid coefficients yet). Reserved bits are sent as 0; one set means a frame
  // whose meaning this host does not know.
  if (f.status & st::kGyroOverrange) return frame_name(f) + ": gyro over-range (status " + hex4(f.status) + ")";
  if (f.status & st::kAccelOverrange) return frame_name(f) + ": accelerometer over-range (status " + hex4(f.status) + ")";
  if (f.status & ~kKnownStatus)
    return frame_name(f) + ": unknown status bits " + hex4(static_cast<std::uint16_t>(f.status & ~kKnownStatus)) +
           " (reserved, must be 0)";
  static const char* const axis = "xyz";
  for (std::size_t i = 0; i < 3; ++i) {
    if (std::abs(static_cast<double>(f.gyro[i])) > limits_.gyro_counts_max[i])
      return frame_name(f) + ": gyro " + axis[i] + " counts " + std::to_string(f.gyro[i]) +
             " beyond what the probe type can measure (±" + std::to_string(std::llround(limits_.gyro_counts_max[i])) +
             " per frame)";
    if (std::abs(static_cast<double>(f.accel[i])) > limits_.accel_counts_max[i])
      return frame_name(f) + ": accelerometer " + axis[i] + " counts " + std::to_string(f.accel[i]) +
             " beyond what the probe type can measure (±" + std::to_string(std::llround(limits_.accel_counts_max[i])) +
             " per frame)";
  }
  if (f.time_us == 0) return frame_name(f) + ": probe time 0 (the time at the end of a period is after power-up)";
  std::optional<std::string> why;
  if (have_previous_) {
    const std::uint32_t step = f.sequence - previous_sequence_;  // modulo 2^32
    if (step == 0) {
      why = frame_name(f) + ": sequence repeated";
    } else if (step >= 0x80000000u) {
      why = frame_name(f) + ": sequence went back from " + std::to_string(previous_sequence_);
    } else if (f.time_us <= previous_time_us_) {
      why = frame_name(f) + ": probe time went back from " + std::to_string(previous_time_us_) + " to " +
            std::to_string(f.time_us) + " µs";
    } else {
      // Each frame ends one period after the one before, on the probe's own clock: a quarter of a
      // period is far beyond a crystal's error and far below a lost or doubled frame.
      const double expected_us = static_cast<double>(step) * limits_.period_s * 1e6;
      const double seen_us = static_cast<double>(f.time_us - previous_time_us_);
      if (std::abs(seen_us - expected_us) > 0.25 * limits_.period_s * 1e6)
        why = frame_name(f) + ": probe time advanced " + std::to_string(f.time_us - previous_time_us_) + " µs over " +
              std::to_string(step) + (step == 1 ? " period" : " periods") + " of " +
              std::to_string(std::llround(limits_.period_s * 1e6)) + " µs";
      else
        missing_ = step - 1u;
    }
  }
  if (!why) {  // a frame not believed is not the reference for the next one
    previous_sequence_ = f.sequence;
    previous_time_us_ = f.time_us;
    have_previous_ = true;
  }
  return why;
}

bool FrameChecker::turning(const wire::probe::DataFrame& f) const {
  for (std::size_t i = 0; i < 3; ++i)
    if (std::abs(static_cast<double>(f.gyro[i])) > limits_.rest_gyro_counts_max[i]) return true;
  return false;
}

}  // namespace fogcal::bench
