#include "probe_attitude.hpp"

#include <Eigen/Core>
#include <algorithm>
#include <cmath>

#include "fogcal/model/attitude.hpp"

namespace fogcal::sim {

namespace probe = wire::probe;

void ProbeAttitude::configure(const std::optional<wire::coeff::Correction>& correction, int output_rate_hz) {
  correction_ = correction;
  rate_hz_ = std::max(1, output_rate_hz);
  window_frames_ = std::min<std::size_t>(65535, static_cast<std::size_t>(std::lround(kWindowSeconds * rate_hz_)));
  hold_off_frames_ = static_cast<std::size_t>(std::lround(kHoldOffSeconds * rate_hz_));
  window_.clear();
  outside_range_ = 0;
  hold_ = hold_off_frames_;
}

std::optional<probe::AttitudeFrame> ProbeAttitude::add(const probe::DataFrame& f) {
  if (correction_) {
    // Step 1 of the correction: counts over the period → count rates; then the file's equations.
    const double period = 1.0 / rate_hz_;
    std::array<double, 3> na{}, ng{};
    for (std::size_t i = 0; i < 3; ++i) {
      na[i] = f.accel[i] / period;
      ng[i] = f.gyro[i] / period;
    }
    // At the frame's temperature: the gyro block's channel, the one the calibration's points carry.
    const double temperature = f.gyro_temperature_degc();
    const wire::coeff::CorrectedSample c = wire::coeff::apply(wire::coeff::at_temperature(*correction_, temperature), na, ng);
    const bool outside = !wire::coeff::within_calibrated_range(*correction_, temperature);
    const double rate = std::sqrt(c.rate[0] * c.rate[0] + c.rate[1] * c.rate[1] + c.rate[2] * c.rate[2]);
    const bool overrange = f.status & (probe::data_status::kGyroOverrange | probe::data_status::kAccelOverrange);
    if (overrange || !(rate <= kRestRate)) {
      window_.clear();
      outside_range_ = 0;
      hold_ = hold_off_frames_;
    } else if (hold_ > 0) {
      --hold_;
    } else {
      window_.push_back({c.specific_force, c.rate, outside});
      outside_range_ += outside;
      if (window_.size() > window_frames_) {
        outside_range_ -= window_.front().outside_range;
        window_.pop_front();
      }
    }
  }
  if ((f.sequence + 1u) % static_cast<std::uint32_t>(rate_hz_) != 0) return std::nullopt;

  probe::AttitudeFrame a;
  a.sequence = f.sequence;
  a.time_us = f.time_us;
  if (!correction_) {
    a.status = probe::attitude_status::kNoCoefficients;
    return a;
  }
  if (window_.empty()) {
    a.status = probe::attitude_status::kMoving;
    return a;
  }
  Eigen::Vector3d force = Eigen::Vector3d::Zero(), rate = Eigen::Vector3d::Zero();
  for (const Sample& s : window_) {  // oldest first
    force += Eigen::Vector3d(s.specific_force[0], s.specific_force[1], s.specific_force[2]);
    rate += Eigen::Vector3d(s.rate[0], s.rate[1], s.rate[2]);
  }
  const double n = static_cast<double>(window_.size());
  force /= n;
  rate /= n;
  const model::Survey s = model::survey_from_sensors(force, rate);
  std::uint16_t status = 0;
  if (window_.size() < window_frames_) status |= probe::attitude_status::kWindowFilling;
  if (outside_range_ > 0) status |= probe::attitude_status::kOutsideCalibratedTemperature;
  if (s.inclination < kNearVertical || s.inclination > units::kPi - kNearVertical)
    status |= probe::attitude_status::kNearVertical;
  return probe::make_attitude_frame(f.sequence, f.time_us, static_cast<std::uint16_t>(window_.size()), status, s.inclination,
                                    s.azimuth, s.toolface, s.gyro_toolface, {force[0], force[1], force[2]},
                                    {rate[0], rate[1], rate[2]});
}

}  // namespace fogcal::sim
