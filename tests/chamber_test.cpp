// The thermal chamber: the described register codec (wire::RegisterField), the bench file's
// [chamber] section, and bench::ModbusChamber against fogcal-sim's chamber over loopback (TCP,
// and RTU on its pty), with the chamber's faults driven through the control port.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <fstream>
#include <functional>
#include <limits>
#include <random>
#include <thread>

#include "fogcal/bench/bench_file.hpp"
#include "fogcal/bench/modbus_chamber.hpp"
#include "fogcal/wire/register_field.hpp"
#include "minimal_bench.hpp"
#include "sim_process.hpp"
#include "wait_for.hpp"

namespace fogcal {
namespace {

using bench::ChamberError;
using bench::ModbusChamber;
using Kind = ChamberError::Kind;
using wire::RegisterField;
using wire::RegisterType;
using Clock = std::chrono::steady_clock;
using namespace std::chrono_literals;

// ---------------------------------------------------------------- the codec

TEST(RegisterField, EveryTypeAndWordOrderRoundTripsToTheNearestCount) {
  std::mt19937_64 rng(7);
  const RegisterType types[] = {RegisterType::U16, RegisterType::I16, RegisterType::U32, RegisterType::I32, RegisterType::F32};
  const wire::WordOrder orders[] = {wire::WordOrder::ABCD, wire::WordOrder::CDAB, wire::WordOrder::BADC, wire::WordOrder::DCBA};
  for (RegisterType type : types) {
    for (wire::WordOrder order : orders) {
      RegisterField f;
      f.type = type;
      f.word_order = order;
      f.scale = 0.1;
      f.offset = type == RegisterType::U16 || type == RegisterType::U32 ? -50.0 : 0.0;  // unsigned: −50 … °C
      std::uniform_real_distribution<double> degc(-40.0, 200.0);
      for (int k = 0; k < 200; ++k) {
        const double v = degc(rng);
        const auto regs = f.encode(v);
        ASSERT_TRUE(regs) << wire::to_string(type) << " " << v;
        ASSERT_EQ(static_cast<int>(regs->size()), f.width());
        // Integers: within half a count (0.05 °C); f32: within its relative precision.
        const double tol = type == RegisterType::F32 ? 1e-6 * std::abs(v / f.scale) * f.scale + 1e-12 : 0.5 * f.scale + 1e-9;
        EXPECT_NEAR(f.decode(regs->data()), v, tol) << wire::to_string(type) << " " << wire::to_string(order);
      }
    }
  }
}

TEST(RegisterField, ValuesThatDoNotFitAreNeverEncoded) {
  RegisterField f;
  f.type = RegisterType::I16;
  f.scale = 0.1;
  EXPECT_FALSE(f.encode(3276.8));   // 32768 counts
  EXPECT_TRUE(f.encode(3276.7));
  EXPECT_FALSE(f.encode(-3276.9));
  EXPECT_FALSE(f.encode(std::nan("")));
  EXPECT_FALSE(f.encode(std::numeric_limits<double>::infinity()));
  f.type = RegisterType::U16;
  EXPECT_FALSE(f.encode(-0.1));     // no wrap to 65535
  f.type = RegisterType::F32;
  f.scale = 1.0;
  EXPECT_FALSE(f.encode(1e39));     // beyond float
  const std::uint16_t nan_regs[2] = {0x7FC0, 0x0000};
  EXPECT_TRUE(std::isnan(f.decode(nan_regs)));
  // The word order of a 32-bit value: 25.5 as f32 is 0x41CC0000.
  const std::uint16_t abcd[2] = {0x41CC, 0x0000}, cdab[2] = {0x0000, 0x41CC};
  EXPECT_EQ(f.decode(abcd), 25.5);
  f.word_order = wire::WordOrder::CDAB;
  EXPECT_EQ(f.decode(cdab), 25.5);
}

// ---------------------------------------------------------------- the bench file

const std::string kBench = std::string(test::kMinimalBench) + R"([chamber]
uri = "tcp://127.0.0.1:1503"
unit_id = 2
timeout_ms = 300
min_set_point_degc = -40
max_set_point_degc = 150
max_ramp_degc_per_min = 3
set_point = { address = 300, type = "i16", scale = 0.1 }
air_temperature = { address = 100, register = "input", type = "f32", word_order = "CDAB", access = "r" }
run = { address = 400, run_value = 2, stop_value = 1 }
alarm = { address = 401, mask = 0x00FF }
ramp = { address = 302, type = "u16", scale = 0.01, access = "w" }
)";

TEST(ChamberBenchFile, ACompleteSectionIsRead) {
  const bench::BenchFile b = bench::parse_bench(kBench, "lab.toml");
  ASSERT_TRUE(b.chamber);
  const bench::ChamberConfig& c = *b.chamber;
  EXPECT_EQ(c.name, "t");  // the bench's
  EXPECT_EQ(c.unit_id, 2);
  EXPECT_EQ(c.timeout, 300ms);
  EXPECT_EQ(c.min_set_point_degc, -40.0);
  EXPECT_EQ(c.max_set_point_degc, 150.0);
  EXPECT_EQ(c.max_ramp_degc_per_min, 3.0);
  EXPECT_EQ(c.set_point.address, 300);
  EXPECT_EQ(c.set_point.type, RegisterType::I16);
  EXPECT_EQ(c.set_point.scale, 0.1);
  EXPECT_EQ(c.set_point.access, wire::RegisterAccess::ReadWrite);
  EXPECT_EQ(c.air_temperature.table, wire::RegisterTable::Input);
  EXPECT_EQ(c.air_temperature.type, RegisterType::F32);
  EXPECT_EQ(c.air_temperature.word_order, wire::WordOrder::CDAB);
  EXPECT_EQ(c.run.address, 400);
  EXPECT_EQ(c.run_value, 2u);
  EXPECT_EQ(c.stop_value, 1u);
  EXPECT_EQ(c.alarm_mask, 0xFFu);
  ASSERT_TRUE(c.ramp);
  EXPECT_EQ(c.ramp->access, wire::RegisterAccess::Write);
  EXPECT_FALSE(bench::parse_bench(test::kMinimalBench, "x.toml").chamber);
}

/// The error of kBench with `from` replaced by `to`.
std::string error_of(const std::string& from, const std::string& to) {
  std::string text = kBench;
  const auto at = text.find(from);
  if (at == std::string::npos) return "test error: '" + from + "' not in the bench file";
  text.replace(at, from.size(), to);
  try {
    (void)bench::parse_bench(text, "lab.toml");
  } catch (const bench::InputError& e) {
    return e.what();
  }
  return "no error";
}

TEST(ChamberBenchFile, EveryBadValueIsOneLineNamingTheFileLineAndKey) {
  EXPECT_EQ(error_of("max_set_point_degc = 150", "max_set_point_degc = -50"),
            "lab.toml:15: chamber.max_set_point_degc: must be above min_set_point_degc");
  EXPECT_EQ(error_of("type = \"i16\", scale", "type = \"i17\", scale"),
            "lab.toml:17: chamber.set_point.type: must be u16, i16, u32, i32 or f32, got 'i17'");
  EXPECT_EQ(error_of("access = \"r\" }", "access = \"w\" }"), "lab.toml:18: chamber.air_temperature: fogcal reads it: access must be r or rw");
  EXPECT_EQ(error_of("run = { address = 400,", "run = { address = 400, register = \"input\","),
            "lab.toml:19: chamber.run: fogcal writes it: input registers are read only (register = \"holding\")");
  EXPECT_EQ(error_of("stop_value = 1", "stop_value = 2"), "lab.toml:19: chamber.run: run_value and stop_value must differ");
  EXPECT_EQ(error_of("mask = 0x00FF", "scale = 2.0"), "lab.toml:20: chamber.alarm.scale: unknown field");
  EXPECT_EQ(error_of("alarm = { address = 401,", "alarm = { address = 401, type = \"f32\","),
            "lab.toml:20: chamber.alarm.type: must be an integer type (u16, i16, u32, i32): it is a word of bits or a command");
  // −40 … 150 °C at 0.01 °C does not fit an i16 (±327.67 °C fits; 150 / 0.001 does not).
  EXPECT_EQ(error_of("scale = 0.1 }", "scale = 0.001 }"),
            "lab.toml:17: chamber.set_point: the set point limit -40 °C does not fit its i16 register with scale 0.001 and offset 0");
  EXPECT_EQ(error_of("set_point = { address = 300, type = \"i16\", scale = 0.1 }\n", ""),
            "lab.toml:10: chamber.set_point: missing table [chamber.set_point]");
  EXPECT_EQ(error_of("address = 300", "address = 65536"),
            "lab.toml:17: chamber.set_point.address: must be an integer from 0 to 65535, got 65536");
  EXPECT_EQ(error_of("address = 100, register", "address = 65535, register"),
            "lab.toml:18: chamber.air_temperature.address: must be an integer from 0 to 65534, got 65535");
  EXPECT_EQ(error_of("uri = \"tcp://127.0.0.1:1503\"", "uri = \"serial:///dev/ttyS0\""),
            "lab.toml:11: chamber.uri: 'serial:///dev/ttyS0': scheme: serial:// is the probe's line; the chamber is tcp:// "
            "(Modbus TCP) or rtu:// (Modbus RTU)");
  EXPECT_EQ(error_of("max_ramp_degc_per_min = 3", "max_ramp = 3"), "lab.toml:16: chamber.max_ramp: unknown field");
  EXPECT_EQ(error_of("ramp = { address = 302,", "ramp = { address = 300,"),
            "lab.toml:21: chamber.ramp: its registers (holding 300 (u16 × 0.01)) overlap chamber.set_point's (holding 300 (i16 × 0.1))");
  // The same address in the other table is another register.
  EXPECT_EQ(error_of("alarm = { address = 401,", "alarm = { address = 100,"), "no error");
}

// ---------------------------------------------------------------- the driver against fogcal-sim

bool wait_for(const std::function<bool()>& done) { return test::wait_for(done, 10000ms, 10ms); }

/// fogcal-sim's default chamber map (docs/chamber-modbus.md) at `uri`.
bench::ChamberConfig sim_chamber(const std::string& uri) {
  bench::ChamberConfig c;
  c.name = "sim";
  c.uri = uri;
  c.timeout = 500ms;  // a pty under ASan on a loaded 2-core machine answered later than 200 ms
  c.retries = 1;
  c.backoff = 20ms;
  c.reconnect_attempts = 3;
  auto f = [](int address, RegisterType type, double scale, wire::RegisterAccess access) {
    RegisterField r;
    r.address = address;
    r.type = type;
    r.scale = scale;
    r.access = access;
    return r;
  };
  c.set_point = f(0, RegisterType::I16, 0.1, wire::RegisterAccess::ReadWrite);
  c.air_temperature = f(1, RegisterType::I16, 0.1, wire::RegisterAccess::Read);
  c.run = f(2, RegisterType::U16, 1.0, wire::RegisterAccess::ReadWrite);
  c.alarm = f(3, RegisterType::U16, 1.0, wire::RegisterAccess::Read);
  c.ramp = f(4, RegisterType::U16, 0.1, wire::RegisterAccess::ReadWrite);
  c.min_set_point_degc = -20.0;
  c.max_set_point_degc = 100.0;
  c.max_ramp_degc_per_min = 5.0;
  return c;
}

/// A fast world: ×200, the air's lag 60 s and the block's 300 s of world time.
test::SimProcess fast_sim() {
  return test::SimProcess({"--time-scale", "200", "--noise", "none", "--seed", "4", "--chamber-air-lag", "60",
                           "--probe-block-lag", "300"});
}

void drives_the_air_to_the_set_point(test::SimProcess& sim, ModbusChamber& chamber) {
  chamber.connect();
  EXPECT_EQ(sim.status()["chamber"]["set_point_degC"].get<double>(), 25.0);
  bench::ChamberState s = chamber.read_state();
  EXPECT_NEAR(s.air_degc, 25.0, 0.05);
  EXPECT_FALSE(s.running);
  EXPECT_FALSE(s.alarm);
  chamber.set_set_point(45.0);
  chamber.run();
  s = chamber.read_state();
  EXPECT_TRUE(s.running);
  EXPECT_NEAR(s.set_point_degc, 45.0, 1e-9);
  // 20 °C at 5 °C/min and a 60 s lag: ≈ 5 min of world time, 1.5 s at ×200.
  EXPECT_TRUE(wait_for([&] { return std::abs(chamber.read_state().air_degc - 45.0) < 0.2; }))
      << chamber.read_state().air_degc;
  // The block lags the air by its 300 s time constant, and follows it.
  const double block = sim.status()["chamber"]["block_degC"].get<double>();
  EXPECT_GT(block, 26.0);
  EXPECT_LT(block, 44.9);
  chamber.stop();
  EXPECT_FALSE(chamber.read_state().running);
}

TEST(ModbusChamber, DrivesTheSimulatedAirToItsSetPointOverTcp) {
  test::SimProcess sim = fast_sim();
  ModbusChamber chamber(sim_chamber("tcp://" + sim.endpoints["chamber_tcp"].get<std::string>()));
  drives_the_air_to_the_set_point(sim, chamber);
  EXPECT_EQ(chamber.counters().timeouts, 0u);
}

TEST(ModbusChamber, DrivesTheSimulatedAirToItsSetPointOverRtu) {
  test::SimProcess sim = fast_sim();
  ModbusChamber chamber(sim_chamber("rtu://" + sim.endpoints["chamber_rtu"].get<std::string>() + "?baud=115200"));
  drives_the_air_to_the_set_point(sim, chamber);
}

TEST(ModbusChamber, TheProbesTemperatureChannelReportsTheBlock) {
  test::SimProcess sim = fast_sim();
  ModbusChamber chamber(sim_chamber("tcp://" + sim.endpoints["chamber_tcp"].get<std::string>()));
  chamber.connect();
  auto frame_now = [&] {  // a new probe connection gets the frames made from now on
    const int fd = test::connect_tcp(sim.endpoints["probe_tcp"]);
    EXPECT_GE(fd, 0);
    test::Link probe(fd);
    return probe.next_frame();
  };
  const std::optional<wire::probe::DataFrame> first = frame_now();
  ASSERT_TRUE(first);
  EXPECT_NEAR(0.01 * first->gyro_temperature_cdeg, 25.0, 0.05);
  chamber.set_set_point(85.0);
  chamber.run();
  // The block's temperature rises through the probe's channels (0.01 °C) as the status says.
  ASSERT_TRUE(wait_for([&] { return sim.status()["chamber"]["block_degC"].get<double>() > 30.0; }));
  const std::optional<wire::probe::DataFrame> f = frame_now();
  ASSERT_TRUE(f);
  const double block = sim.status()["chamber"]["block_degC"].get<double>();
  EXPECT_GT(0.01 * f->gyro_temperature_cdeg, 30.0 - 0.01);
  EXPECT_LE(0.01 * f->gyro_temperature_cdeg, block + 0.01);
  EXPECT_EQ(f->gyro_temperature_cdeg, f->accel_temperature_cdeg);
}

TEST(ModbusChamber, ASetPointOutsideTheLimitsIsRefusedBeforeAnythingIsWritten) {
  test::SimProcess sim = fast_sim();
  ModbusChamber chamber(sim_chamber("tcp://" + sim.endpoints["chamber_tcp"].get<std::string>()));
  chamber.connect();
  const auto writes = chamber.counters().writes;
  const auto requests = sim.status()["chamber"]["modbus_requests"].get<int>();
  for (double bad : {100.5, -20.5, std::nan(""), std::numeric_limits<double>::infinity()}) {
    try {
      chamber.set_set_point(bad);
      ADD_FAILURE() << bad << " was written";
    } catch (const ChamberError& e) {
      EXPECT_EQ(e.kind(), Kind::Refused);
      EXPECT_NE(std::string(e.what()).find("outside the bench file's limits -20…100 °C"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("nothing written"), std::string::npos) << e.what();
    }
  }
  EXPECT_EQ(chamber.counters().writes, writes);
  EXPECT_EQ(sim.status()["chamber"]["modbus_requests"].get<int>(), requests);
  EXPECT_EQ(sim.status()["chamber"]["set_point_degC"].get<double>(), 25.0);
}

TEST(ModbusChamber, ASetPointTheChamberRefusesIsRefused) {
  test::SimProcess sim = fast_sim();
  ModbusChamber chamber(sim_chamber("tcp://" + sim.endpoints["chamber_tcp"].get<std::string>()));
  chamber.connect();
  ASSERT_EQ(sim.control("chamber-refuse on"), "ok");
  try {
    chamber.set_set_point(45.0);
    FAIL() << "accepted";
  } catch (const ChamberError& e) {
    EXPECT_EQ(e.kind(), Kind::Refused);
    EXPECT_EQ(std::string(e.what()), "chamber 'sim' (" + chamber.describe() +
                                         "): writing the set point 45 °C at holding 0 (i16 × 0.1): refused: ILLEGAL DATA "
                                         "VALUE (exception 03)");
  }
  ASSERT_EQ(sim.control("chamber-refuse off"), "ok");
  chamber.set_set_point(45.0);
  EXPECT_EQ(sim.status()["chamber"]["set_point_degC"].get<double>(), 45.0);
}

TEST(ModbusChamber, AnAlarmIsReportedAndStopsTheChamber) {
  test::SimProcess sim = fast_sim();
  ModbusChamber chamber(sim_chamber("tcp://" + sim.endpoints["chamber_tcp"].get<std::string>()));
  chamber.connect();
  chamber.set_set_point(60.0);
  chamber.run();
  ASSERT_EQ(sim.control("chamber-alarm 4"), "ok");
  const bench::ChamberState s = chamber.read_state();
  EXPECT_TRUE(s.alarm);
  EXPECT_EQ(s.alarm_bits, 4u);
  EXPECT_FALSE(s.running);
  ASSERT_EQ(sim.control("chamber-alarm 0"), "ok");
  EXPECT_FALSE(chamber.read_state().alarm);
}

TEST(ModbusChamber, AChamberThatDoesNotAnswerTimesOutAndIsReachedAgainAfterwards) {
  test::SimProcess sim = fast_sim();
  ModbusChamber chamber(sim_chamber("tcp://" + sim.endpoints["chamber_tcp"].get<std::string>()));
  std::vector<std::string> events;
  chamber.set_event_sink([&](const std::string& line) { events.push_back(line); });
  chamber.connect();
  ASSERT_EQ(sim.control("chamber-no-reply"), "ok");
  try {
    (void)chamber.read_state();
    FAIL() << "read";
  } catch (const ChamberError& e) {
    // The retry reconnects and its connect's read gets no reply either: the link is not working.
    EXPECT_TRUE(e.kind() == Kind::Timeout || e.kind() == Kind::ConnectionLost) << e.what();
    EXPECT_NE(std::string(e.what()).find("chamber 'sim'"), std::string::npos) << e.what();
  }
  EXPECT_GE(chamber.counters().timeouts, 1u);
  ASSERT_FALSE(events.empty());
  EXPECT_NE(events.front().find("no reply within 500 ms"), std::string::npos) << events.front();
  ASSERT_EQ(sim.control("chamber-no-reply 0"), "ok");
  EXPECT_NEAR(chamber.read_state().air_degc, 25.0, 0.1);
  EXPECT_GE(chamber.counters().reconnects, 1u);
}

TEST(ModbusChamber, AValueNoChamberCanHaveIsABadValue) {
  test::SimProcess sim = fast_sim();
  bench::ChamberConfig c = sim_chamber("tcp://" + sim.endpoints["chamber_tcp"].get<std::string>());
  c.air_temperature.scale = 100.0;  // a wrong map: 25 °C reads 25000 °C
  ModbusChamber chamber(c);
  chamber.connect();
  try {
    (void)chamber.read_state();
    FAIL() << "read";
  } catch (const ChamberError& e) {
    EXPECT_EQ(e.kind(), Kind::BadValue);
    EXPECT_NE(std::string(e.what()).find("the air temperature read at holding 1 (i16 × 100) is 25000 °C"), std::string::npos)
        << e.what();
  }
}

TEST(ModbusChamber, TheBenchFilesMapIsTheOneTheSimulatorServes) {
  // fogcal-sim --bench serves the [chamber] the file describes (here f32 CDAB in input registers).
  const std::string path = ::testing::TempDir() + "/chamber_map.toml";
  std::ofstream(path) << kBench;
  test::SimProcess sim({"--bench", path, "--time-scale", "200", "--noise", "none"});
  bench::ChamberConfig c = *bench::load_bench(path).chamber;
  c.uri = "tcp://" + sim.endpoints["chamber_tcp"].get<std::string>();
  ModbusChamber chamber(c);
  chamber.connect();  // writes the ramp (3 °C/min) to its write-only register
  chamber.set_set_point(33.3);
  chamber.run();
  EXPECT_TRUE(chamber.read_state().running);
  EXPECT_NEAR(sim.status()["chamber"]["set_point_degC"].get<double>(), 33.3, 0.05);
  EXPECT_NEAR(chamber.read_state().air_degc, 25.0, 1.0);
}

}  // namespace
}  // namespace fogcal
