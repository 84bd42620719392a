#include "fogcal/bench/probe_frame.hpp"

#include <algorithm>
#include <array>
#include <cstdio>
#include <cmath>
#include <cstdint>
#include <limits>

namespace fogcal::bench {

namespace {

std::int32_t held(std::int64_t v) {
  if (v > std::numeric_limits<std::int32_t>::max()) return std::numeric_limits<std::int32_t>::max();
  if (v < std::numeric_limits<std::int32_t>::min()) return std::numeric_limits<std::int32_t>::min();
  return static_cast<std::int32_t>(v);
}

std::array<std::int32_t, 3> probe_axes(const model::ChannelSet& set, const std::array<std::int32_t, 3>& channels) {
  const std::array<std::int64_t, 3> wide{channels[0], channels[1], channels[2]};
  const std::array<std::int64_t, 3> mapped = set.to_probe_axes(wide);
  return {held(mapped[0]), held(mapped[1]), held(mapped[2])};
}

std::array<std::int32_t, 3> channels_of(const model::ChannelSet& set, const std::array<std::int32_t, 3>& axes) {
  const std::array<std::int64_t, 3> wide{axes[0], axes[1], axes[2]};
  const std::array<std::int64_t, 3> mapped = set.to_channels(wide);
  return {held(mapped[0]), held(mapped[1]), held(mapped[2])};
}

std::int16_t centi_degrees(double degc) {
  const double c = std::round(degc * 100.0);
  if (!(c > std::numeric_limits<std::int16_t>::min())) return std::numeric_limits<std::int16_t>::min();
  if (c >= std::numeric_limits<std::int16_t>::max()) return std::numeric_limits<std::int16_t>::max();
  return static_cast<std::int16_t>(c);
}

}  // namespace

wire::probe::DataFrame to_probe_frame(const wire::probe::DataFrame& received, const model::ProbeType& type) {
  if (type.is_canonical_form()) return received;
  wire::probe::DataFrame f = received;
  f.gyro = probe_axes(type.gyro, received.gyro);
  f.accel = probe_axes(type.accel, received.accel);
  f.gyro_temperature_cdeg = centi_degrees(type.temperature_degc(received.gyro_temperature_cdeg));
  f.accel_temperature_cdeg = centi_degrees(type.temperature_degc(received.accel_temperature_cdeg));
  return f;
}

wire::probe::DataFrame to_channel_frame(const wire::probe::DataFrame& frame, double gyro_degc, double accel_degc,
                                        const model::ProbeType& type) {
  wire::probe::DataFrame f = frame;
  f.gyro = channels_of(type.gyro, frame.gyro);
  f.accel = channels_of(type.accel, frame.accel);
  f.gyro_temperature_cdeg = type.temperature_raw(gyro_degc);
  f.accel_temperature_cdeg = type.temperature_raw(accel_degc);
  return f;
}

namespace {

std::uint8_t axis_byte(model::ChannelAxis a) {
  return static_cast<std::uint8_t>(a.axis | (a.sign < 0 ? wire::probe::kChannelNegative : 0));
}
model::ChannelAxis axis_of(std::uint8_t b) {
  return {b & wire::probe::kChannelAxisMask, (b & wire::probe::kChannelNegative) ? -1 : +1};
}
bool near(double a, double b) { return std::abs(a - b) <= 1e-6 * std::max(std::abs(a), std::abs(b)); }
std::string number(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.10g", v);
  return b;
}

}  // namespace

wire::probe::ReportedProbeType reported_type(const model::ProbeType& type) {
  wire::probe::ReportedProbeType r;
  r.known = true;
  for (std::size_t c = 0; c < 3; ++c) {
    r.gyro_counts_per_rad[c] = type.gyro.counts_per_unit[c];
    r.accel_counts_per_m_per_s2_s[c] = type.accel.counts_per_unit[c];
    r.gyro_axes[c] = axis_byte(type.gyro.axis[c]);
    r.accel_axes[c] = axis_byte(type.accel.axis[c]);
  }
  r.temperature_degc_per_count = type.temperature_degc_per_count;
  r.temperature_offset_degc = type.temperature_offset_degc;
  return r;
}

std::optional<std::string> type_disagreement(const model::ProbeType& declared, const wire::probe::ReportedProbeType& reported) {
  if (!reported.known) return std::nullopt;
  const auto triad = [&](const char* sensor, const model::ChannelSet& set, const std::array<double, 3>& scales,
                         const std::array<std::uint8_t, 3>& axes, const char* unit) -> std::optional<std::string> {
    for (std::size_t c = 0; c < 3; ++c) {
      const std::string channel = std::string(sensor) + " channel " + std::to_string(c) + ": ";
      if (axis_of(axes[c]) != set.axis[c])
        return channel + "the probe reports it measures " + model::to_string(axis_of(axes[c])) + ", [probe.type] declares " +
               model::to_string(set.axis[c]);
      if (!near(scales[c], set.counts_per_unit[c]))
        return channel + "the probe reports " + number(scales[c]) + " " + unit + ", [probe.type] declares " +
               number(set.counts_per_unit[c]);
    }
    return std::nullopt;
  };
  if (auto why = triad("gyro", declared.gyro, reported.gyro_counts_per_rad, reported.gyro_axes, "counts per rad")) return why;
  if (auto why = triad("accelerometer", declared.accel, reported.accel_counts_per_m_per_s2_s, reported.accel_axes,
                       "counts per (m/s²)·s"))
    return why;
  if (!near(reported.temperature_degc_per_count, declared.temperature_degc_per_count) ||
      std::abs(reported.temperature_offset_degc - declared.temperature_offset_degc) > 1e-6)
    return "temperature: the probe reports " + number(reported.temperature_degc_per_count) + " °C per count + " +
           number(reported.temperature_offset_degc) + " °C, [probe.type] declares " + number(declared.temperature_degc_per_count) +
           " °C per count + " + number(declared.temperature_offset_degc) + " °C";
  return std::nullopt;
}

}  // namespace fogcal::bench
