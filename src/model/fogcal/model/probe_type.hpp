#pragma once
// A probe type as its maker specifies it: for each channel of the data frame (wire order 0, 1, 2
// of the gyro and of the accelerometer counts) the probe axis it measures, with which sign, and
// its nominal scale; and the scale of the frame's temperature fields. docs/bench-file.md
// §[probe.type] is the format, docs/conventions.md §Probe channels how the mapping composes with
// the probe frame. Everything after the mapping (the sensor model, the solvers) is in the probe
// frame: sensor a is the one along probe axis a, whichever channel carries it.

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include "fogcal/model/sensor_model.hpp"

namespace fogcal::model {

/// Channel c of a triad measures `sign` × probe axis `axis` (0 x, 1 y, 2 z).
struct ChannelAxis {
  int axis = 0;
  int sign = +1;
  bool operator==(const ChannelAxis&) const = default;
};

/// "+x", "-y", …
std::string to_string(ChannelAxis a);
/// "+x", "-x", "x" (= "+x"), … ; any case. nullopt otherwise.
std::optional<ChannelAxis> parse_channel_axis(std::string_view text);

/// One sensor triad's three channels, in the data frame's order.
struct ChannelSet {
  std::array<double, 3> counts_per_unit{};  // nominal, per channel: counts per (m/s²)·s or per rad
  std::array<ChannelAxis, 3> axis{{{0, +1}, {1, +1}, {2, +1}}};
  bool operator==(const ChannelSet&) const = default;

  /// Each probe axis carried by exactly one channel (the mapping is a signed permutation).
  bool is_permutation() const;
  bool is_identity() const { return axis == ChannelSet{}.axis; }
  /// The channel that carries probe axis `a`.
  int channel_of(int a) const;

  /// Counts along the probe axes from the channels' counts: out[axis(c)] = sign(c) · in[c].
  template <class T>
  std::array<T, 3> to_probe_axes(const std::array<T, 3>& channels) const {
    std::array<T, 3> out{};
    for (std::size_t c = 0; c < 3; ++c) out[static_cast<std::size_t>(axis[c].axis)] = axis[c].sign < 0 ? T(-channels[c]) : channels[c];
    return out;
  }
  /// The inverse: channel c's counts from the probe axes' counts.
  template <class T>
  std::array<T, 3> to_channels(const std::array<T, 3>& probe_axes) const {
    std::array<T, 3> out{};
    for (std::size_t c = 0; c < 3; ++c) {
      const T v = probe_axes[static_cast<std::size_t>(axis[c].axis)];
      out[c] = axis[c].sign < 0 ? T(-v) : v;
    }
    return out;
  }
  /// The nominal scale of the sensor along each probe axis.
  Eigen::Vector3d per_axis() const;
};

struct ProbeType {
  ChannelSet accel{{NominalScales::kSimulatedAccel, NominalScales::kSimulatedAccel, NominalScales::kSimulatedAccel}};
  ChannelSet gyro{{NominalScales::kSimulatedGyro, NominalScales::kSimulatedGyro, NominalScales::kSimulatedGyro}};
  /// °C = raw × temperature_degc_per_count + temperature_offset_degc, for both temperature fields.
  double temperature_degc_per_count = 0.01;
  double temperature_offset_degc = 0.0;

  /// The type's nominal scales along the probe axes (what the sensor model quotes errors against).
  NominalScales nominal() const { return {accel.per_axis(), gyro.per_axis()}; }
  double temperature_degc(double raw) const { return raw * temperature_degc_per_count + temperature_offset_degc; }
  /// The data frame's temperature field for `degc`, rounded and held within i16.
  std::int16_t temperature_raw(double degc) const;
  /// The channels, scales and temperature scale equal.
  bool same_as(const ProbeType& o) const {
    return accel == o.accel && gyro == o.gyro && temperature_degc_per_count == o.temperature_degc_per_count &&
           temperature_offset_degc == o.temperature_offset_degc;
  }
  /// The simulated type's channels (fogcal-sim's default): identity mapping, 0.01 °C.
  bool is_canonical_form() const {
    return accel.is_identity() && gyro.is_identity() && temperature_degc_per_count == 0.01 && temperature_offset_degc == 0.0;
  }
};

}  // namespace fogcal::model
