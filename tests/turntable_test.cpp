// bench::ModbusTurntable against fogcal-sim over loopback (TCP, and RTU on the pty), with the
// simulator's faults driven through its control port; and against a tiny in-test Modbus server
// that serves values no real stand should (NaN, out of range, wrong magic).
#include <gtest/gtest.h>
#include <modbus/modbus.h>
#include <netinet/in.h>
#include <sys/socket.h>

#include <atomic>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <chrono>
#include <cmath>
#include <functional>
#include <limits>
#include <thread>

#include "fogcal/bench/modbus_turntable.hpp"
#include "fogcal/model/units.hpp"
#include "fogcal/wire/stand_registers.hpp"
#include "fogcal/wire/word32.hpp"
#include "wait_for.hpp"
#include "sim_process.hpp"

namespace fogcal {
namespace {

using bench::ModbusTurntable;
using bench::TurntableConfig;
using bench::TurntableError;
using Kind = TurntableError::Kind;
using Clock = std::chrono::steady_clock;
using namespace std::chrono_literals;
using units::kArcsec;
using units::kDeg;
namespace reg = wire::stand::reg;

std::vector<std::string> fast_args(std::vector<std::string> extra = {}) {
  return test::fast_sim_args(100, 3, std::move(extra));
}

TurntableConfig config_for(const std::string& uri, int axes = 3) {
  TurntableConfig c;
  c.name = "sim";
  c.uri = uri;
  c.axes = axes;
  c.timeout = 200ms;
  c.retries = 3;
  c.backoff = 20ms;
  c.reconnect_attempts = 10;
  return c;
}
TurntableConfig tcp_config(test::SimProcess& sim, int axes = 3) {
  return config_for("tcp://" + sim.endpoints["modbus_tcp"].get<std::string>(), axes);
}

using test::wait_for;

void home(ModbusTurntable& t, int axis) {
  t.home(axis);
  ASSERT_TRUE(wait_for([&] { return t.read_state().axes[axis].homed; }));
}

/// The acknowledged sequence number of `axis`, read by a separate client.
std::uint16_t ack_of(test::SimProcess& sim, int axis) {
  modbus_t* ctx = modbus_new_tcp("127.0.0.1", test::port_of(sim.endpoints["modbus_tcp"]));
  std::uint16_t v = 0xFFFF;
  if (modbus_connect(ctx) == 0) modbus_read_registers(ctx, reg::axis_base(axis) + reg::kCommandAck, 1, &v);
  modbus_close(ctx);
  modbus_free(ctx);
  return v;
}

/// Moves an axis, waits until it is in position and checks it is there (to the stand's 30″).
void move_and_settle(ModbusTurntable& t, int axis, double target) {
  t.move_to(axis, target);
  ASSERT_TRUE(wait_for([&] { return t.read_state().axes[axis].in_position; }));
  EXPECT_NEAR(t.read_state().axes[axis].position, target, 30.0 * kArcsec);
}

/// fogcal-sim and a driver connected to it over TCP.
class ConnectedTurntable : public ::testing::Test {
 protected:
  void SetUp() override { t.connect(); }
  test::SimProcess sim{fast_args()};
  ModbusTurntable t{tcp_config(sim)};
};

std::string message_of(const std::function<void()>& f, Kind expected) {
  try {
    f();
  } catch (const TurntableError& e) {
    EXPECT_EQ(static_cast<int>(e.kind()), static_cast<int>(expected)) << e.what();
    return e.what();
  }
  ADD_FAILURE() << "no TurntableError";
  return {};
}

TEST(Turntable, ConnectReadsIdentityLimitsAndState) {
  test::SimProcess sim(fast_args());
  ModbusTurntable t(tcp_config(sim));
  EXPECT_EQ(t.describe(), "modbus tcp://" + sim.endpoints["modbus_tcp"].get<std::string>() + " unit 1");
  t.connect();
  EXPECT_EQ(t.axis_count(), 3);
  EXPECT_EQ(t.counts_per_rev(), 1u << 24);
  EXPECT_NEAR(t.limits(1).min, -10.0 * kDeg, 1e-9);
  EXPECT_NEAR(t.limits(1).max, 190.0 * kDeg, 1e-9);
  EXPECT_NEAR(t.limits(0).max_rate, 20.0 * kDeg, 1e-6);
  const auto s = t.read_state();
  ASSERT_EQ(s.axes.size(), 3u);
  EXPECT_FALSE(s.estop);
  EXPECT_EQ(s.counts_per_rev, 1u << 24);
  for (const auto& a : s.axes) {
    EXPECT_FALSE(a.homed);
    EXPECT_FALSE(a.moving);
    EXPECT_TRUE(std::isfinite(a.position));
  }
}

TEST(Turntable, WrongAxisCountOrWordOrderIsProtocol) {
  test::SimProcess sim(fast_args({"--word-order", "CDAB"}));
  ModbusTurntable one(tcp_config(sim, 1));
  EXPECT_NE(message_of([&] { one.connect(); }, Kind::Protocol).find("the stand has 3 axes, the bench file says 1"),
            std::string::npos);
  ModbusTurntable abcd(tcp_config(sim));
  EXPECT_NE(message_of([&] { abcd.connect(); }, Kind::Protocol).find("word order is CDAB"), std::string::npos);
  auto c = tcp_config(sim);
  c.word_order = wire::WordOrder::CDAB;
  ModbusTurntable cdab(c);
  cdab.connect();
  EXPECT_NEAR(cdab.limits(1).max, 190.0 * kDeg, 1e-9);  // decoded in the stand's word order
}

TEST_F(ConnectedTurntable, HomeMoveInPositionTcp) {
  const int ax = 1;
  EXPECT_NE(message_of([&] { t.move_to(ax, 45.0 * kDeg); }, Kind::NotHomed).find("not homed"), std::string::npos);
  home(t, ax);
  t.move_to(ax, 45.0 * kDeg);
  EXPECT_TRUE(t.read_state().axes[ax].moving);
  ASSERT_TRUE(wait_for([&] { return t.read_state().axes[ax].in_position; }));
  const auto s = t.read_state().axes[ax];
  EXPECT_NEAR(s.position, 45.0 * kDeg, 30.0 * kArcsec);  // the in-position window
  EXPECT_NEAR(s.encoder_counts / double(1u << 24) * 2.0 * units::kPi, s.position, 1e-5);
  EXPECT_NEAR(sim.status()["axes"][ax]["position_deg"].get<double>(), 45.0, 30.0 / 3600.0);
  EXPECT_EQ(ack_of(sim, ax), 2);  // home, move: one sequence number each
}

TEST_F(ConnectedTurntable, RateModeAndStop) {
  home(t, 0);
  t.run_at(0, -10.0 * kDeg, 20.0 * kDeg);
  ASSERT_TRUE(wait_for([&] { return t.read_state().axes[0].rate_stable; }));
  EXPECT_NEAR(t.read_state().axes[0].velocity, -10.0 * kDeg, 1e-4 * kDeg);
  t.stop(0);
  ASSERT_TRUE(wait_for([&] { return !t.read_state().axes[0].moving; }));
  EXPECT_EQ(t.read_state().axes[0].velocity, 0.0);
}

TEST(Turntable, BadTargetsAreRefused) {
  test::SimProcess sim(fast_args());
  auto c = tcp_config(sim);
  c.travel[0] = {-30.0 * kDeg, 30.0 * kDeg};
  ModbusTurntable t(c);
  t.connect();
  home(t, 1);
  const auto exceptions = sim.status()["modbus_exceptions"].get<int>();
  // The stand's soft limit: ILLEGAL DATA VALUE, named with the stand and axis.
  const std::string m = message_of([&] { t.move_to(1, 500.0 * kDeg); }, Kind::Refused);
  EXPECT_NE(m.find("stand 'sim'"), std::string::npos) << m;
  EXPECT_NE(m.find("axis 1 (inclination)"), std::string::npos) << m;
  EXPECT_NE(m.find("ILLEGAL DATA VALUE"), std::string::npos) << m;
  message_of([&] { t.run_at(1, 1000.0 * kDeg); }, Kind::Refused);
  EXPECT_EQ(sim.status()["modbus_exceptions"].get<int>(), exceptions + 2);
  EXPECT_EQ(ack_of(sim, 1), 1);  // only the home was accepted
  // Refused here, never sent: not finite, beyond the bench file's travel, no such axis.
  const auto requests = t.counters().requests;
  message_of([&] { t.move_to(1, std::numeric_limits<double>::quiet_NaN()); }, Kind::Refused);
  message_of([&] { t.move_to(1, 10.0 * kDeg, -1.0); }, Kind::Refused);
  EXPECT_NE(message_of([&] { t.move_to(0, 40.0 * kDeg); }, Kind::Refused).find("travel"), std::string::npos);
  message_of([&] { t.move_to(3, 0.0); }, Kind::Refused);
  EXPECT_EQ(t.counters().requests, requests);
  EXPECT_FALSE(t.read_state().axes[1].moving);
}

TEST(Turntable, RtuOnThePty) {
  test::SimProcess sim(fast_args());
  ModbusTurntable t(config_for("rtu://" + sim.endpoints["modbus_rtu"].get<std::string>() +
                               "?baud=115200&parity=N&data=8&stop=1"));
  t.connect();
  home(t, 0);
  ASSERT_NO_FATAL_FAILURE(move_and_settle(t, 0, -12.5 * kDeg));
  message_of([&] { t.move_to(0, 1e9 * kDeg); }, Kind::Refused);
}

TEST_F(ConnectedTurntable, LateReplyTcpNeitherDesynchronisesNorRepeatsTheCommand) {
  home(t, 0);
  const auto exceptions = sim.status()["modbus_exceptions"].get<int>();
  // The move's reply comes 500 ms late (the timeout is 200 ms): applied at once, reply lost.
  ASSERT_EQ(sim.control("modbus-delay 500 1"), "ok");
  t.move_to(0, 30.0 * kDeg);
  EXPECT_GE(t.counters().timeouts, 1u);
  EXPECT_GE(t.counters().reconnects, 1u);
  EXPECT_EQ(sim.status()["modbus_delayed"], 1);
  EXPECT_EQ(ack_of(sim, 0), 2);  // once
  ASSERT_TRUE(wait_for([&] { return t.read_state().axes[0].in_position; }));
  EXPECT_NEAR(t.read_state().axes[0].position, 30.0 * kDeg, 30.0 * kArcsec);
  EXPECT_EQ(sim.status()["modbus_exceptions"].get<int>(), exceptions);  // no BUSY from a second execute
  // The next command and reads are in step.
  ASSERT_NO_FATAL_FAILURE(move_and_settle(t, 0, -5.0 * kDeg));
  EXPECT_EQ(ack_of(sim, 0), 3);
}

TEST_F(ConnectedTurntable, DroppedCommandIsRetriedWithTheSameSequenceNumber) {
  home(t, 2);
  ASSERT_EQ(sim.control("modbus-drop 1"), "ok");  // the request is lost: not applied, no reply
  t.move_to(2, 20.0 * kDeg);
  EXPECT_GE(t.counters().retries, 1u);
  EXPECT_EQ(sim.status()["modbus_dropped"], 1);
  EXPECT_EQ(ack_of(sim, 2), 2);
  ASSERT_TRUE(wait_for([&] { return t.read_state().axes[2].in_position; }));
  EXPECT_NEAR(t.read_state().axes[2].position, 20.0 * kDeg, 30.0 * kArcsec);
}

TEST(Turntable, LateReplyRtuIsFlushed) {
  test::SimProcess sim(fast_args());
  ModbusTurntable t(config_for("rtu://" + sim.endpoints["modbus_rtu"].get<std::string>()));
  t.connect();
  home(t, 0);
  t.move_to(0, 15.0 * kDeg);
  ASSERT_TRUE(wait_for([&] { return t.read_state().axes[0].in_position; }));
  ASSERT_EQ(sim.control("modbus-delay 300 1"), "ok");
  const auto s = t.read_state();  // the first read times out; its late reply is discarded
  EXPECT_GE(t.counters().timeouts, 1u);
  EXPECT_NEAR(s.axes[0].position, 15.0 * kDeg, 30.0 * kArcsec);
  EXPECT_TRUE(s.axes[0].homed);
  EXPECT_FALSE(s.axes[1].homed);
  ASSERT_NO_FATAL_FAILURE(move_and_settle(t, 0, 25.0 * kDeg));
  EXPECT_EQ(ack_of(sim, 0), 3);
}

TEST_F(ConnectedTurntable, DisconnectIsReconnectedTransparently) {
  home(t, 0);
  ASSERT_EQ(sim.control("modbus-disconnect"), "ok");
  std::this_thread::sleep_for(50ms);
  const auto s = t.read_state();
  EXPECT_TRUE(s.axes[0].homed);
  EXPECT_EQ(t.counters().reconnects, 1u);
  t.move_to(0, 10.0 * kDeg);
  ASSERT_TRUE(wait_for([&] { return t.read_state().axes[0].in_position; }));
}

TEST_F(ConnectedTurntable, RestartThatLosesHomingIsReported) {
  home(t, 2);
  ASSERT_EQ(sim.control("modbus-restart 200"), "ok");
  std::this_thread::sleep_for(30ms);
  const std::string m = message_of([&] { t.read_state(); }, Kind::NotHomed);
  EXPECT_NE(m.find("axis 2 (toolface) is no longer homed"), std::string::npos) << m;
  // Still connected; the stand refuses a move, and we say why.
  EXPECT_FALSE(t.read_state().axes[2].homed);
  message_of([&] { t.move_to(2, 10.0 * kDeg); }, Kind::NotHomed);
  home(t, 2);
  ASSERT_NO_FATAL_FAILURE(move_and_settle(t, 2, 10.0 * kDeg));
}

TEST(Turntable, StandGoneIsConnectionLost) {
  auto sim = std::make_unique<test::SimProcess>(fast_args());
  auto c = tcp_config(*sim);
  c.reconnect_attempts = 3;
  ModbusTurntable t(c);
  t.connect();
  ASSERT_EQ(sim->terminate(), 0);
  const auto t0 = Clock::now();
  message_of([&] { t.read_state(); }, Kind::ConnectionLost);
  EXPECT_LT(Clock::now() - t0, 3s);  // bounded: never retries forever
}

// A stand that takes the connection but never answers: the message says it was reached and what
// failed after (not "cannot connect", which sends the operator to the cabling), for each attempt
// and at the end.
TEST(Turntable, AStandThatConnectsButNeverAnswersIsNamedSo) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  ASSERT_GE(fd, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof addr;
  ASSERT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr), 0);
  ASSERT_EQ(::listen(fd, 8), 0);  // the kernel completes the handshakes; nobody reads or answers
  ASSERT_EQ(::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len), 0);
  auto c = config_for("tcp://127.0.0.1:" + std::to_string(ntohs(addr.sin_port)));
  c.retries = 0;
  c.reconnect_attempts = 2;
  ModbusTurntable t(c);
  std::vector<std::string> events;
  t.set_event_sink([&](const std::string& line) { events.push_back(line); });
  const std::string m = message_of([&] { t.connect(); }, Kind::ConnectionLost);
  ::close(fd);
  EXPECT_NE(m.find("no working connection after 2 attempts; the last: connected, but reading its identity failed: "),
            std::string::npos)
      << m;
  EXPECT_EQ(m.find("cannot connect"), std::string::npos) << m;
  ASSERT_EQ(events.size(), 2u) << ::testing::PrintToString(events);
  EXPECT_NE(events[1].find("connect attempt 2 of 2 failed (connected, but reading its identity failed: "), std::string::npos)
      << events[1];
}

// What the driver does about a faulty link reaches its event sink (the run's log), one line each,
// naming the stand, the request and what happens next; not only its counters.
TEST(Turntable, LinkTroubleIsReportedToTheEventSink) {
  auto sim = std::make_unique<test::SimProcess>(fast_args());
  auto c = tcp_config(*sim);
  c.reconnect_attempts = 2;
  ModbusTurntable t(c);
  std::vector<std::string> events;
  t.set_event_sink([&](const std::string& line) { events.push_back(line); });
  const auto count = [&](const std::string& part) {
    return std::count_if(events.begin(), events.end(), [&](const std::string& e) { return e.find(part) != std::string::npos; });
  };
  t.connect();
  home(t, 0);
  EXPECT_TRUE(events.empty());
  ASSERT_EQ(sim->control("modbus-delay 500 1"), "ok");  // one timeout, then a reconnect
  t.move_to(0, 30.0 * kDeg);
  ASSERT_GE(events.size(), 2u);
  EXPECT_EQ(events[0].rfind("stand 'sim' (modbus " + c.uri + " unit 1): axis 0 (azimuth): move to 30", 0), 0u) << events[0];
  EXPECT_NE(events[0].find("no reply within 200 ms"), std::string::npos) << events[0];
  EXPECT_NE(events[0].find("attempt 1 of 4; reconnecting, retrying"), std::string::npos) << events[0];
  EXPECT_EQ(count(": reconnected (connect attempt 1)"), static_cast<long>(t.counters().reconnects));
  EXPECT_GE(count("no reply within"), 1);
  ASSERT_EQ(sim->terminate(), 0);  // the stand is gone: each attempt reported, then given up
  events.clear();
  EXPECT_THROW(t.read_state(), TurntableError);
  EXPECT_EQ(count("link lost"), 1) << ::testing::PrintToString(events);
  EXPECT_EQ(count("reconnect attempt 1 of 2 failed"), 1) << ::testing::PrintToString(events);
  EXPECT_EQ(count("reconnect attempt 2 of 2 failed"), 1) << ::testing::PrintToString(events);
}

TEST_F(ConnectedTurntable, EStopIsReportedAndRefusesMotion) {
  home(t, 0);
  t.run_at(0, 15.0 * kDeg);
  ASSERT_EQ(sim.control("estop"), "ok");
  auto s = t.read_state();
  EXPECT_TRUE(s.estop);
  EXPECT_TRUE(s.axes[0].estop);
  EXPECT_EQ(s.axes[0].fault_code, 4);
  EXPECT_FALSE(s.axes[0].enabled);
  ASSERT_TRUE(wait_for([&] { return !t.read_state().axes[0].moving; }));
  EXPECT_NE(message_of([&] { t.run_at(0, 5.0 * kDeg); }, Kind::Fault).find("e-stop"), std::string::npos);
  t.stop(0);  // must work on a stopped, e-stopped axis
  t.release_estop();
  EXPECT_FALSE(t.read_state().estop);
  t.run_at(0, 5.0 * kDeg);
  t.estop();  // by Modbus
  EXPECT_TRUE(t.read_state().axes[0].estop);
  t.quick_stop_all();  // never throws
}

TEST_F(ConnectedTurntable, LatchedFaultUntilReset) {
  home(t, 0);
  ASSERT_EQ(sim.control("fault 0 17"), "ok");
  const auto s = t.read_state().axes[0];
  EXPECT_TRUE(s.fault);
  EXPECT_EQ(s.fault_code, 17);
  EXPECT_NE(message_of([&] { t.move_to(0, 10.0 * kDeg); }, Kind::Fault).find("fault code 17 (drive fault) is latched"),
            std::string::npos);
  t.reset_fault(0);
  EXPECT_FALSE(t.read_state().axes[0].fault);
  t.move_to(0, 10.0 * kDeg);
  ASSERT_TRUE(wait_for([&] { return t.read_state().axes[0].in_position; }));
}

TEST(Turntable, WatchdogConfiguredAtConnectAndFed) {
  test::SimProcess sim(fast_args());
  auto c = tcp_config(sim);
  c.watchdog_ms = 150;
  ModbusTurntable t(c);
  t.connect();
  home(t, 0);
  t.run_at(0, 10.0 * kDeg);
  for (int i = 0; i < 6; ++i) {
    std::this_thread::sleep_for(50ms);
    t.kick_watchdog();
  }
  EXPECT_FALSE(t.read_state().watchdog_tripped);
  EXPECT_TRUE(t.read_state().axes[0].moving);
  std::this_thread::sleep_for(300ms);  // starved (reads do not feed it)
  const auto s = t.read_state();
  EXPECT_TRUE(s.watchdog_tripped);
  EXPECT_EQ(s.axes[0].fault_code, 3);
}

TEST(Turntable, QuickStopAllStopsEveryAxisAndFailsFastWithoutAStand) {
  auto sim = std::make_unique<test::SimProcess>(fast_args());
  ModbusTurntable t(tcp_config(*sim));
  t.connect();
  home(t, 0);
  home(t, 2);
  t.run_at(0, 10.0 * kDeg);
  t.run_at(2, -10.0 * kDeg);
  ASSERT_EQ(sim->control("fault 1 16"), "ok");  // a faulted axis does not stop the others' stop
  t.quick_stop_all();
  ASSERT_TRUE(wait_for([&] {
    const auto s = t.read_state();
    return !s.axes[0].moving && !s.axes[2].moving;
  }));
  ASSERT_EQ(sim->terminate(), 0);
  const auto t0 = Clock::now();
  t.quick_stop_all();
  EXPECT_LT(Clock::now() - t0, 1s);  // one attempt, not retries × reconnects × axes
}

TEST(Turntable, UriErrors) {
  auto make = [](const std::string& uri) { ModbusTurntable t(config_for(uri)); };
  EXPECT_THROW(make("tcp://127.0.0.1"), bench::InputError);
  EXPECT_THROW(make("tcp://127.0.0.1:99999"), bench::InputError);
  EXPECT_THROW(make("rtu://dev/ttyS0"), bench::InputError);
  EXPECT_THROW(make("rtu:///dev/ttyS0?baud=fast"), bench::InputError);
  EXPECT_THROW(make("rtu:///dev/ttyS0?parity=X"), bench::InputError);
  EXPECT_THROW(make("serial:///dev/ttyS0"), bench::InputError);
  EXPECT_NO_THROW(make("rtu:///dev/ttyS0?baud=9600&parity=even&data=8&stop=2"));
}

// ------------------------------------------------ a stand that serves impossible values

class FakeStand {
 public:
  /// Registers as a stand of one axis would have them, then `edit` changes some. Addresses from
  /// `registers` on are refused (ILLEGAL DATA ADDRESS).
  explicit FakeStand(const std::function<void(std::uint16_t*)>& edit, int registers = 400) {
    ctx_ = modbus_new_tcp("127.0.0.1", 0);
    map_ = modbus_mapping_new(0, 0, registers, 0);
    auto f32 = [&](int at, float v) {
      const auto p = wire::encode_f32(v, wire::WordOrder::ABCD);
      map_->tab_registers[at] = p[0];
      map_->tab_registers[at + 1] = p[1];
    };
    std::uint16_t* r = map_->tab_registers;
    r[reg::kMagic] = wire::stand::kMagic;
    r[reg::kMapVersion] = 1;
    r[reg::kAxisCount] = 1;
    const int b = reg::axis_base(0);
    f32(b + reg::kSoftLimitMin, -360.0f);
    f32(b + reg::kSoftLimitMax, 360.0f);
    f32(b + reg::kMaxVelocity, 20.0f);
    f32(b + reg::kMaxAcceleration, 20.0f);
    f32(b + reg::kActualPosition, 12.0f);
    edit(r);
    modbus_set_indication_timeout(ctx_, 2, 0);  // the serving loop ends by itself
    listen_ = modbus_tcp_listen(ctx_, 1);
    sockaddr_in addr{};
    socklen_t len = sizeof addr;
    ::getsockname(listen_, reinterpret_cast<sockaddr*>(&addr), &len);
    port_ = ntohs(addr.sin_port);
    thread_ = std::jthread([this] {
      int s = listen_;
      const int fd = modbus_tcp_accept(ctx_, &s);
      if (fd < 0) return;
      std::uint8_t q[MODBUS_TCP_MAX_ADU_LENGTH];
      for (;;) {
        const int rc = modbus_receive(ctx_, q);
        if (rc <= 0) break;
        modbus_reply(ctx_, q, rc, map_);
      }
    });
  }
  ~FakeStand() {
    ::shutdown(listen_, SHUT_RDWR);  // wakes an accept that never got a client
    thread_ = {};                    // the client has gone: the serving loop has ended
    modbus_close(ctx_);
    ::close(listen_);
    modbus_mapping_free(map_);
    modbus_free(ctx_);
  }
  std::string uri() const { return "tcp://127.0.0.1:" + std::to_string(port_); }

 private:
  modbus_t* ctx_;
  modbus_mapping_t* map_;
  int listen_ = -1, port_ = 0;
  std::jthread thread_;
};

void put_f32(std::uint16_t* r, int at, float v) {
  const auto p = wire::encode_f32(v, wire::WordOrder::ABCD);
  r[at] = p[0];
  r[at + 1] = p[1];
}

TEST(Turntable, AngleScalingOfTheRegisters) {
  FakeStand centidegrees([](std::uint16_t*) {});  // the same numbers, read as 0.01°
  auto c = config_for(centidegrees.uri(), 1);
  c.units_per_deg = 100.0;
  ModbusTurntable t(c);
  t.connect();
  EXPECT_NEAR(t.limits(0).max, 3.6 * kDeg, 1e-9);
  EXPECT_NEAR(t.limits(0).max_rate, 0.2 * kDeg, 1e-9);
  EXPECT_NEAR(t.read_state().axes[0].position, 0.12 * kDeg, 1e-9);
}

TEST(Turntable, ImpossibleValuesAreBadValueNeverTargets) {
  const int b = reg::axis_base(0);
  {
    FakeStand good([](std::uint16_t*) {});
    ModbusTurntable t(config_for(good.uri(), 1));
    t.connect();
    EXPECT_NEAR(t.read_state().axes[0].position, 12.0 * kDeg, 1e-9);
  }
  {
    FakeStand nan([&](std::uint16_t* r) { put_f32(r, b + reg::kActualPosition, std::nanf("")); });
    ModbusTurntable t(config_for(nan.uri(), 1));
    EXPECT_NE(message_of([&] { t.connect(); }, Kind::BadValue).find("actual position"), std::string::npos);
  }
  {  // un-homed, the encoder zero is arbitrary: far is not wrong; homed, it is
    FakeStand far([&](std::uint16_t* r) { put_f32(r, b + reg::kActualPosition, 5000.0f); });
    ModbusTurntable t(config_for(far.uri(), 1));
    t.connect();
    EXPECT_NEAR(t.read_state().axes[0].position, 5000.0 * kDeg, 1e-6);
  }
  {
    FakeStand far([&](std::uint16_t* r) {
      put_f32(r, b + reg::kActualPosition, 5000.0f);
      r[b + reg::kStatus] = wire::stand::status::kHomed;
    });
    ModbusTurntable t(config_for(far.uri(), 1));
    EXPECT_NE(message_of([&] { t.connect(); }, Kind::BadValue).find("beyond the soft limits"), std::string::npos);
  }
  {
    FakeStand fast([&](std::uint16_t* r) { put_f32(r, b + reg::kActualVelocity, 1e6f); });
    ModbusTurntable t(config_for(fast.uri(), 1));
    message_of([&] { t.connect(); }, Kind::BadValue);
  }
  {
    FakeStand limits([&](std::uint16_t* r) { put_f32(r, b + reg::kSoftLimitMax, std::numeric_limits<float>::infinity()); });
    ModbusTurntable t(config_for(limits.uri(), 1));
    message_of([&] { t.connect(); }, Kind::BadValue);
  }
  {  // a short axis block: the message says what was read and the first address refused
    FakeStand short_block([](std::uint16_t*) {}, b + reg::kAxisBlockSize - 1);
    ModbusTurntable t(config_for(short_block.uri(), 1));
    EXPECT_NE(message_of([&] { t.connect(); }, Kind::Protocol)
                  .find("not the configured stand: axis 0 (azimuth) block at 100: read 30 registers, the stand "
                        "refused address 129 (ILLEGAL DATA ADDRESS (exception 02))"),
              std::string::npos);
  }
  {
    FakeStand other([](std::uint16_t* r) { r[reg::kMagic] = 0x1234; });
    ModbusTurntable t(config_for(other.uri(), 1));
    EXPECT_NE(message_of([&] { t.connect(); }, Kind::Protocol).find("magic 0x1234"), std::string::npos);
  }
}

}  // namespace
}  // namespace fogcal

namespace fogcal {
namespace {

// fogcal-sim --bench FILE: the simulated bench is the one the file describes, and the driver
// is built from the same file.
TEST(SimBench, SimulatorAndDriverFromOneBenchFile) {
  const std::string path = ::testing::TempDir() + "/one-axis.toml";
  {
    std::ofstream f(path);
    f << "[bench]\nname = \"bench-test\"\n[site]\nlatitude_deg = -33.5\nheight_m = 20\n"
         "gravity_m_per_s2 = 9.7963\n[turntable]\nuri = \"tcp://127.0.0.1:1\"\naxes = 1\n"
         "word_order = \"DCBA\"\ntimeout_ms = 200\n[probe]\nuri = \"tcp://127.0.0.1:1\"\nsample_rate_hz = 25\n"
         "[simulator]\nseed = 77\nnoise = \"none\"\ntime_scale = 100\n";
  }
  const std::string truth = ::testing::TempDir() + "/one-axis-truth.json";
  test::SimProcess sim({"--bench", path, "--truth-out", truth});
  std::ifstream in(truth);
  const auto j = nlohmann::json::parse(in);
  EXPECT_EQ(j["seed"], 77);
  EXPECT_EQ(j["stand"]["axis_count"], 1);
  EXPECT_NEAR(j["site"]["latitude_deg"].get<double>(), -33.5, 1e-12);
  EXPECT_NEAR(j["site"]["gravity_m_per_s2"].get<double>(), 9.7963, 1e-12);
  EXPECT_EQ(j["noise"]["preset"], "none");

  auto b = bench::load_bench(path);
  b.turntable.uri = "tcp://" + sim.endpoints["modbus_tcp"].get<std::string>();  // as --turntable does
  ModbusTurntable t(b.turntable);
  t.connect();  // axis count 1 and word order DCBA both match
  EXPECT_EQ(t.axis_count(), 1);
  EXPECT_EQ(t.read_state().axes.size(), 1u);
  home(t, 0);
  ASSERT_NO_FATAL_FAILURE(move_and_settle(t, 0, 33.0 * kDeg));
  // The command line wins over the file.
  test::SimProcess three({"--bench", path, "--stand-axes", "3"});
  auto c = b.turntable;
  c.uri = "tcp://" + three.endpoints["modbus_tcp"].get<std::string>();
  ModbusTurntable wrong(c);
  message_of([&] { wrong.connect(); }, Kind::Protocol);
}

TEST(SimBench, BadBenchFileIsOneLineAndExit2) {
  const std::string path = ::testing::TempDir() + "/bad-bench.toml";
  const std::string err = ::testing::TempDir() + "/bad-bench.err";
  {
    std::ofstream f(path);
    f << "[bench]\nname = \"x\"\n[site]\nlatitude_deg = 0\nheight_m = 0\n[turntable]\nuri = \"tcp://127.0.0.1:1\"\n"
         "[probe]\nuri = \"tcp://127.0.0.1:2\"\n[simulator]\nseed = 1\nspeed = 3\n";
  }
  const int rc = std::system((std::string(FOGCAL_SIM_PATH) + " --bench " + path + " >/dev/null 2>" + err).c_str());
  ASSERT_TRUE(WIFEXITED(rc));
  EXPECT_EQ(WEXITSTATUS(rc), 2);
  std::ifstream in(err);
  std::stringstream text;
  text << in.rdbuf();
  EXPECT_EQ(text.str(), "fogcal-sim: " + path + ":12: simulator.speed: unknown field\n");
}

}  // namespace
}  // namespace fogcal
