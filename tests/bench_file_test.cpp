// Bench files: the shipped ones parse to what they say; bad ones give one line naming file and line.
#include <gtest/gtest.h>

#include <cmath>

#include "fogcal/bench/bench_file.hpp"
#include "input_error_of.hpp"
#include "minimal_bench.hpp"
#include "fogcal/model/probe_type.hpp"
#include "fogcal/model/units.hpp"

namespace fogcal {
namespace {

using bench::InputError;
using namespace std::chrono_literals;
using units::kDeg;

TEST(BenchFile, ShippedSimulatorBench) {
  const auto b = bench::load_bench(std::string(FOGCAL_SOURCE_DIR) + "/benches/sim.toml");
  EXPECT_EQ(b.name, "fogcal-sim");
  EXPECT_NEAR(b.site.latitude, 30.67 * kDeg, 1e-12);
  EXPECT_EQ(b.site.height, 500.0);
  EXPECT_FALSE(b.site.surveyed_gravity);
  EXPECT_EQ(b.turntable.protocol, "modbus");
  EXPECT_EQ(b.turntable.name, "fogcal-sim");
  EXPECT_EQ(b.turntable.uri, "tcp://127.0.0.1:1502");
  EXPECT_EQ(b.turntable.axes, 3);
  EXPECT_EQ(b.turntable.word_order, wire::WordOrder::ABCD);
  EXPECT_EQ(b.turntable.timeout, 300ms);
  EXPECT_EQ(b.turntable.axis_base[2], 300);
  EXPECT_NEAR(b.turntable.travel[1].max, 190.0 * kDeg, 1e-12);
  EXPECT_TRUE(std::isinf(b.turntable.travel[0].max));
  EXPECT_EQ(b.probe.uri, "tcp://127.0.0.1:4001");
  EXPECT_EQ(b.probe.sample_rate_hz, 10.0);
  ASSERT_TRUE(b.probe.noise);
  EXPECT_NEAR(b.probe.noise->gyro[1].angle_random_walk, 0.006 * units::kDegPerRootHour, 1e-15);
  EXPECT_NEAR(b.probe.noise->gyro[2].bias_instability, 0.02 * units::kDegPerHour, 1e-15);
  EXPECT_NEAR(b.probe.noise->accel[0].white, 10.0 * units::kMicroG, 1e-15);
  EXPECT_NEAR(b.probe.noise->sample_period, 0.1, 1e-15);
  EXPECT_TRUE(b.probe.noise->quantized);
  EXPECT_EQ(b.simulator.seed, 1u);
  EXPECT_EQ(b.simulator.noise, "default");
  EXPECT_EQ(b.simulator.time_scale, 20.0);
}

TEST(BenchFile, ShippedSingleAxisExample) {
  const auto b = bench::load_bench(std::string(FOGCAL_SOURCE_DIR) + "/benches/single-axis-example.toml");
  EXPECT_EQ(b.turntable.axes, 1);
  EXPECT_EQ(b.turntable.unit_id, 3);
  EXPECT_EQ(b.turntable.word_order, wire::WordOrder::CDAB);
  EXPECT_EQ(b.turntable.uri.rfind("rtu:///dev/ttyUSB0?baud=115200", 0), 0u);
  EXPECT_EQ(b.turntable.watchdog_ms, 1000);
  EXPECT_NEAR(b.turntable.travel[0].min, -720.0 * kDeg, 1e-12);
  ASSERT_TRUE(b.site.surveyed_gravity);
  EXPECT_EQ(*b.site.surveyed_gravity, 9.79362);
  EXPECT_EQ(b.probe.max_crc_errors_per_point, 2u);
  EXPECT_NEAR(b.probe.noise->gyro[2].bias_instability, 0.03 * units::kDegPerHour, 1e-15);
  EXPECT_FALSE(b.simulator.seed);
}

const char* const kGood = test::kMinimalBench;

TEST(BenchFile, MinimalFileHasTheDefaults) {
  const auto b = bench::parse_bench(kGood, "min.toml");
  EXPECT_EQ(b.turntable.unit_id, 1);
  EXPECT_EQ(b.turntable.axes, 3);
  EXPECT_EQ(b.turntable.retries, 3);
  EXPECT_EQ(b.turntable.watchdog_ms, 0);
  EXPECT_EQ(b.turntable.units_per_deg, 1.0);
  EXPECT_FALSE(b.probe.noise);
  EXPECT_EQ(b.probe.frame_timeout, 2000ms);
  // The simulated probe type, and the plausibility bounds of docs/model.md §Plausibility.
  EXPECT_EQ(b.probe.type.nominal(), model::NominalScales{});
  EXPECT_TRUE(b.probe.type.is_canonical_form());
  EXPECT_EQ(b.probe.type_name, "");
  EXPECT_EQ(b.probe.scale_error_limit_ppm, 50000.0);
  EXPECT_EQ(b.probe.misalignment_limit_deg, 1.0);
}

TEST(BenchFile, ProbeTypeAndPlausibilityBounds) {
  const auto b = bench::parse_bench(std::string(kGood) +
                                        "scale_error_limit_ppm = 20000\nmisalignment_limit_deg = 0.5\n"
                                        "[probe.type]\nname = \"FOG-HALF\"\ngyro_counts_per_rad = 1e6\n"
                                        "accel_counts_per_m_per_s2_s = 20000\n",
                                    "type.toml");
  EXPECT_EQ(b.probe.type_name, "FOG-HALF");
  EXPECT_EQ(b.probe.type.temperature_degc_per_count, 0.01);
  EXPECT_EQ(b.probe.type.nominal().gyro, Eigen::Vector3d::Constant(1e6));
  EXPECT_EQ(b.probe.type.nominal().accel, Eigen::Vector3d::Constant(20000.0));
  EXPECT_TRUE(b.probe.type.gyro.is_identity() && b.probe.type.accel.is_identity());
  EXPECT_EQ(b.probe.scale_error_limit_ppm, 20000.0);
  EXPECT_EQ(b.probe.misalignment_limit_deg, 0.5);
}

// The complete example of docs/bench-file.md §[probe.type]: per-channel scales, channels mapped
// and signed, a temperature scale of its own; the nominal scales land on the probe axes.
TEST(BenchFile, ProbeTypeWithMappedChannelsAndATemperatureScale) {
  const auto b = bench::parse_bench(std::string(kGood) +
                                        "[probe.type]\nname = \"FOG-ROT\"\ngyro_counts_per_rad = 1.0e6\n"
                                        "gyro_channels = [\"+z\", \"-y\", \"+x\"]\n"
                                        "accel_counts_per_m_per_s2_s = [20000.0, 20000.0, 10000.0]\n"
                                        "accel_channels = [\"Y\", \"+x\", \"-z\"]\n"
                                        "temperature_degc_per_count = 0.00390625\ntemperature_offset_degc = -40.0\n",
                                    "rot.toml");
  const model::ProbeType& t = b.probe.type;
  EXPECT_EQ(b.probe.type_name, "FOG-ROT");
  EXPECT_EQ(t.gyro.axis[0], (model::ChannelAxis{2, +1}));
  EXPECT_EQ(t.gyro.axis[1], (model::ChannelAxis{1, -1}));
  EXPECT_EQ(t.gyro.axis[2], (model::ChannelAxis{0, +1}));
  EXPECT_EQ(t.accel.axis[0], (model::ChannelAxis{1, +1}));
  EXPECT_EQ(t.accel.axis[2], (model::ChannelAxis{2, -1}));
  EXPECT_EQ(t.nominal().accel, Eigen::Vector3d(20000.0, 20000.0, 10000.0));  // z is channel 2's
  EXPECT_EQ(t.nominal().gyro, Eigen::Vector3d::Constant(1.0e6));
  EXPECT_EQ(t.temperature_degc(1024.0), -36.0);
  EXPECT_FALSE(t.is_canonical_form());
}

std::string error_of(const std::string& text) {
  return test::input_error_of([&] { bench::parse_bench(text, "bad.toml"); }, text);
}

TEST(BenchFile, BadFilesGiveOneLineNamingFileLineAndField) {
  const std::string good = kGood;
  EXPECT_EQ(error_of(good + "bogus = 1\n"), "bad.toml:10: probe.bogus: unknown field");
  EXPECT_EQ(error_of(good + "[extra]\n"), "bad.toml:10: extra: unknown field");
  EXPECT_EQ(error_of(good + "sample_rate_hz = \"fast\"\n"), "bad.toml:10: probe.sample_rate_hz: must be a number");
  EXPECT_EQ(error_of(good + "sample_rate_hz = 12.5\n"),
            "bad.toml:10: probe.sample_rate_hz: must be a whole number of Hz, got 12.5");
  EXPECT_EQ(error_of(good + "[probe.noise]\ngyro_bias_instability_deg_per_h = [1, 2]\n"),
            "bad.toml:11: probe.noise.gyro_bias_instability_deg_per_h: must be a number or an array of 3 numbers (x, y, z)");
  EXPECT_EQ(error_of(good + "[probe.noise]\naccel_white_ug_per_root_hz = -1\n"),
            "bad.toml:11: probe.noise.accel_white_ug_per_root_hz: must be between 0 and 1e+06, got -1");
  EXPECT_EQ(error_of(good + "[probe.type]\ngyro_counts_per_rad = 0\n"),
            "bad.toml:11: probe.type.gyro_counts_per_rad: must be between 1 and 1e+12, got 0");
  EXPECT_EQ(error_of(good + "[probe.type]\nsign = [1, 1, 1]\n"), "bad.toml:11: probe.type.sign: unknown field");
  EXPECT_EQ(error_of(good + "[probe.type]\ngyro_counts_per_rad = [1e6, 1e6]\n"),
            "bad.toml:11: probe.type.gyro_counts_per_rad: must be a number or an array of 3 numbers (channels 0, 1, 2)");
  EXPECT_EQ(error_of(good + "[probe.type]\naccel_counts_per_m_per_s2_s = [2e4, 0, 2e4]\n"),
            "bad.toml:11: probe.type.accel_counts_per_m_per_s2_s: must be between 0.001 and 1e+12, got 0");
  EXPECT_EQ(error_of(good + "[probe.type]\ngyro_channels = [\"+z\", \"-y\", \"z\"]\n"),
            "bad.toml:11: probe.type.gyro_channels: channels 0 and 2 both measure probe axis z (each axis exactly once)");
  EXPECT_EQ(error_of(good + "[probe.type]\naccel_channels = [\"+x\", \"+w\", \"+z\"]\n"),
            "bad.toml:11: probe.type.accel_channels: channel 1: must be +x, -x, +y, -y, +z or -z");
  EXPECT_EQ(error_of(good + "[probe.type]\naccel_channels = [\"+x\", \"+y\"]\n"),
            "bad.toml:11: probe.type.accel_channels: must be an array of 3 probe axes, e.g. [\"+x\", \"+y\", \"+z\"] (channels 0, 1, 2)");
  EXPECT_EQ(error_of(good + "[probe.type]\ntemperature_degc_per_count = 0\n"),
            "bad.toml:11: probe.type.temperature_degc_per_count: must be at least 1e-06 in size, got 0");
  EXPECT_EQ(error_of(good + "scale_error_limit_ppm = 0\n"),
            "bad.toml:10: probe.scale_error_limit_ppm: must be between 1 and 1e+06, got 0");
  EXPECT_EQ(error_of(good + "[simulator]\nnoise = \"loud\"\n"),
            "bad.toml:11: simulator.noise: must be none, default or table1, got 'loud'");
  std::string t = kGood;
  auto replace = [&](const std::string& from, const std::string& to) {
    std::string s = t;
    s.replace(s.find(from), from.size(), to);
    return s;
  };
  EXPECT_EQ(error_of(replace("latitude_deg = 45", "latitude_deg = 95")),
            "bad.toml:4: site.latitude_deg: must be between -90 and 90, got 95");
  EXPECT_EQ(error_of(replace("height_m = 10\n", "")), "bad.toml:3: site.height_m: missing");
  EXPECT_EQ(error_of(replace("uri = \"tcp://127.0.0.1:1502\"", "uri = \"http://x\"")),
            "bad.toml:7: turntable.uri: 'http://x': scheme: 'http://' is not known; expected tcp://HOST:PORT or "
            "rtu:///dev/DEVICE?baud=…");
  // A bad port is refused when the file is read, not when fogcal connects.
  EXPECT_EQ(error_of(replace("uri = \"tcp://127.0.0.1:1502\"", "uri = \"tcp://127.0.0.1:99999\"")),
            "bad.toml:7: turntable.uri: 'tcp://127.0.0.1:99999': port: must be a number from 1 to 65535, got '99999'");
  EXPECT_EQ(error_of(replace("uri = \"tcp://127.0.0.1:4001\"", "uri = \"tcp://127.0.0.1:12ab\"")),
            "bad.toml:9: probe.uri: 'tcp://127.0.0.1:12ab': port: must be a number from 1 to 65535, got '12ab'");
  EXPECT_EQ(error_of(replace("[turntable]\n", "[turntable]\naxes = 2\n")), "bad.toml:7: turntable.axes: must be 1 or 3");
  EXPECT_EQ(error_of(replace("[turntable]\n", "[turntable]\nword_order = \"ADCB\"\n")),
            "bad.toml:7: turntable.word_order: must be ABCD, CDAB, BADC or DCBA, got 'ADCB'");
  EXPECT_EQ(error_of(replace("[turntable]\n", "[turntable]\nprotocol = \"scpi\"\n")),
            "bad.toml:7: turntable.protocol: must be \"modbus\", got 'scpi'");
  EXPECT_EQ(error_of(replace("[turntable]\n", "[turntable]\naxes = 1\naxis_base = [100, 200]\n")),
            "bad.toml:8: turntable.axis_base: must be an array of 1 register addresses");
  EXPECT_EQ(error_of(replace("[probe]", "[turntable.inclination]\nmin_deg = 5\nmax_deg = 1\n[probe]")),
            "bad.toml:8: turntable.inclination: min_deg must be below max_deg");
  EXPECT_EQ(error_of(replace("uri = \"tcp://127.0.0.1:4001\"", "uri = \"rtu:///dev/ttyS1\"")),
            "bad.toml:9: probe.uri: 'rtu:///dev/ttyS1': scheme: rtu:// is the stand's Modbus line; the probe is "
            "tcp:// or serial://");
  EXPECT_EQ(error_of(replace("[bench]\nname = \"t\"\n", "")).rfind("bad.toml", 0), 0u);  // missing [bench]
  EXPECT_EQ(error_of("[bench\n").rfind("bad.toml:1: ", 0), 0u);  // TOML syntax
  EXPECT_EQ(error_of("[bench]\nname = \n").rfind("bad.toml:2: ", 0), 0u);  // TOML syntax
  EXPECT_THROW(bench::load_bench("/nonexistent/bench.toml"), InputError);
}

}  // namespace
}  // namespace fogcal
