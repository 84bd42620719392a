// The probe type's channels (docs/bench-file.md §[probe.type], docs/conventions.md §Probe
// channels): a frame mapped into the probe frame and back, and a probe's reported type checked
// against the declared one, naming the channel.
#include <gtest/gtest.h>

#include <algorithm>
#include <limits>
#include <random>

#include "fogcal/bench/probe_frame.hpp"
#include "fogcal/model/probe_type.hpp"

namespace fogcal {
namespace {

model::ProbeType rotated() {
  model::ProbeType t;
  t.gyro.counts_per_unit = {1.0e6, 1.0e6, 1.0e6};
  t.gyro.axis = {{{2, +1}, {1, -1}, {0, +1}}};  // channels carry +z, -y, +x
  t.accel.counts_per_unit = {20000.0, 20000.0, 10000.0};
  t.accel.axis = {{{1, +1}, {0, +1}, {2, -1}}};  // +y, +x, -z
  t.temperature_degc_per_count = 1.0 / 256.0;
  t.temperature_offset_degc = -40.0;
  return t;
}

TEST(ProbeType, ChannelsMapToTheProbeAxesWithTheirSigns) {
  const model::ProbeType t = rotated();
  wire::probe::DataFrame received;
  received.sequence = 7;
  received.time_us = 700000;
  received.gyro = {100, 200, 300};
  received.accel = {-4, 5, 6};
  received.gyro_temperature_cdeg = 16640;   // 16640/256 − 40 = 25 °C
  received.accel_temperature_cdeg = 16000;  // 22.5 °C
  const wire::probe::DataFrame f = bench::to_probe_frame(received, t);
  EXPECT_EQ(f.gyro, (std::array<std::int32_t, 3>{300, -200, 100}));  // x is channel 2, y is −channel 1, z channel 0
  EXPECT_EQ(f.accel, (std::array<std::int32_t, 3>{5, -4, -6}));
  EXPECT_EQ(f.gyro_temperature_cdeg, 2500);
  EXPECT_EQ(f.accel_temperature_cdeg, 2250);
  EXPECT_EQ(f.sequence, 7u);
  EXPECT_EQ(f.time_us, 700000u);
  // Back to the channels, exactly (what fogcal-sim's probe sends).
  const wire::probe::DataFrame sent = bench::to_channel_frame(f, 25.0, 22.5, t);
  EXPECT_EQ(sent, received);
  // The simulated type maps nothing.
  EXPECT_EQ(bench::to_probe_frame(received, model::ProbeType{}), received);
  // −2³¹ on a negative channel is held at 2³¹ − 1 (beyond any frame limit), not overflowed.
  received.gyro[1] = std::numeric_limits<std::int32_t>::min();
  EXPECT_EQ(bench::to_probe_frame(received, t).gyro[1], std::numeric_limits<std::int32_t>::max());
}

TEST(ProbeType, RandomSignedPermutationsRoundTrip) {
  std::mt19937_64 rng(5);
  std::array<int, 3> order{0, 1, 2};
  for (int k = 0; k < 200; ++k) {
    model::ProbeType t;
    std::shuffle(order.begin(), order.end(), rng);
    for (std::size_t c = 0; c < 3; ++c) t.gyro.axis[c] = {order[c], rng() % 2 ? +1 : -1};
    std::shuffle(order.begin(), order.end(), rng);
    for (std::size_t c = 0; c < 3; ++c) t.accel.axis[c] = {order[c], rng() % 2 ? +1 : -1};
    ASSERT_TRUE(t.gyro.is_permutation() && t.accel.is_permutation());
    wire::probe::DataFrame f;
    for (std::size_t i = 0; i < 3; ++i) {
      f.gyro[i] = static_cast<std::int32_t>(rng() % 2000001) - 1000000;
      f.accel[i] = static_cast<std::int32_t>(rng() % 2000001) - 1000000;
    }
    f.gyro_temperature_cdeg = f.accel_temperature_cdeg = 2500;
    const wire::probe::DataFrame sent = bench::to_channel_frame(f, 25.0, 25.0, t);
    EXPECT_EQ(bench::to_probe_frame(sent, t), f);
    // Channel c carries sign(c) × the probe axis's count.
    for (std::size_t c = 0; c < 3; ++c)
      EXPECT_EQ(sent.gyro[c], t.gyro.axis[c].sign * f.gyro[static_cast<std::size_t>(t.gyro.axis[c].axis)]);
  }
}

TEST(ProbeType, AReportedTypeIsCheckedChannelByChannel) {
  const model::ProbeType declared = rotated();
  EXPECT_FALSE(bench::type_disagreement(declared, bench::reported_type(declared)));
  wire::probe::ReportedProbeType r = bench::reported_type(declared);
  r.gyro_axes[1] = 0x02;  // +z where −y is declared
  EXPECT_EQ(bench::type_disagreement(declared, r).value_or(""),
            "gyro channel 1: the probe reports it measures +z, [probe.type] declares -y");
  r = bench::reported_type(declared);
  r.accel_counts_per_m_per_s2_s[2] = 20000.0;
  EXPECT_EQ(bench::type_disagreement(declared, r).value_or(""),
            "accelerometer channel 2: the probe reports 20000 counts per (m/s²)·s, [probe.type] declares 10000");
  r = bench::reported_type(declared);
  r.accel_counts_per_m_per_s2_s[2] *= 1.0 + 0.5e-6;  // within 1 ppm: agrees
  EXPECT_FALSE(bench::type_disagreement(declared, r));
  r = bench::reported_type(declared);
  r.temperature_offset_degc = 0.0;
  EXPECT_EQ(bench::type_disagreement(declared, r).value_or(""),
            "temperature: the probe reports 0.00390625 °C per count + 0 °C, [probe.type] declares 0.00390625 °C per "
            "count + -40 °C");
  r.known = false;  // a probe that does not know its type: nothing to check
  EXPECT_FALSE(bench::type_disagreement(declared, r));
}

}  // namespace
}  // namespace fogcal
