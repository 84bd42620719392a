#pragma once
// A data frame as the probe sends it (its channels, its temperature fields in its own scale) and
// in the probe frame (docs/bench-file.md §[probe.type], docs/conventions.md §Probe channels):
// counts along probe axes x, y, z, each positive along its axis, temperatures in 0.01 °C. The
// sequencer maps every frame it reads; what it checks, sums and stores is the probe-frame form.

#include <optional>
#include <string>

#include "fogcal/model/probe_type.hpp"
#include "fogcal/wire/probe_protocol.hpp"

namespace fogcal::bench {

/// The probe-frame form of a frame received from a probe of `type`: gyro and accelerometer counts
/// mapped and signed (a count of −2³¹ on a channel of sign − becomes 2³¹ − 1; such a count is
/// beyond any frame limit), both temperatures converted to 0.01 °C (rounded, held within i16).
/// Sequence, time and status are as received. The identity for the simulated type.
wire::probe::DataFrame to_probe_frame(const wire::probe::DataFrame& received, const model::ProbeType& type);

/// What a probe of `type` sends for the probe-frame counts of `frame` and the block temperatures
/// (°C) given: the inverse mapping, temperatures in the type's scale. fogcal-sim's probe.
wire::probe::DataFrame to_channel_frame(const wire::probe::DataFrame& frame, double gyro_degc, double accel_degc,
                                        const model::ProbeType& type);

/// The type as a probe reports it in Identity (protocol 1.2): fogcal-sim's probe.
wire::probe::ReportedProbeType reported_type(const model::ProbeType& type);

/// Empty if what the probe reports agrees with the declared type: each channel's probe axis and
/// sign exactly, each nominal scale and the temperature scale within 1 ppm, the temperature
/// offset within 1e-6 °C. Else the first disagreement, naming the channel, e.g. "gyro channel 1:
/// the probe reports -z, [probe.type] declares +y". A probe that reports no type: empty.
std::optional<std::string> type_disagreement(const model::ProbeType& declared, const wire::probe::ReportedProbeType& reported);

}  // namespace fogcal::bench
