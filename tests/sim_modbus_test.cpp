// fogcal-sim's stand over Modbus TCP and RTU, driven with a libmodbus client; fault injection.
#include <gtest/gtest.h>
#include <modbus/modbus.h>

#include <cerrno>
#include <cstdio>
#include <sys/wait.h>
#include <chrono>
#include <cmath>
#include <fstream>
#include <functional>
#include <limits>

#include "fogcal/wire/stand_registers.hpp"
#include "fogcal/wire/word32.hpp"
#include "sim_process.hpp"
#include "wait_for.hpp"

namespace fogcal {
namespace {

namespace reg = wire::stand::reg;
namespace st = wire::stand::status;
namespace ctl = wire::stand::control;
using Mode = wire::stand::Mode;
using Clock = std::chrono::steady_clock;
constexpr auto kOrder = wire::WordOrder::ABCD;

class Stand {
 public:
  explicit Stand(const std::string& host_port, double timeout_s = 1.0) {
    ctx_ = modbus_new_tcp("127.0.0.1", test::port_of(host_port));
    modbus_set_slave(ctx_, 1);
    set_timeout(timeout_s);
    connected_ = modbus_connect(ctx_) == 0;
  }
  explicit Stand(modbus_t* rtu) : ctx_(rtu) {
    modbus_set_slave(ctx_, 1);
    set_timeout(1.0);
    connected_ = modbus_connect(ctx_) == 0;
  }
  ~Stand() {
    modbus_close(ctx_);
    modbus_free(ctx_);
  }
  bool connected() const { return connected_; }
  void set_timeout(double s) {
    modbus_set_response_timeout(ctx_, static_cast<std::uint32_t>(s), static_cast<std::uint32_t>(std::fmod(s, 1.0) * 1e6));
  }
  void reconnect() {
    modbus_close(ctx_);
    connected_ = modbus_connect(ctx_) == 0;
  }
  modbus_t* ctx() { return ctx_; }

  std::uint16_t read(int addr) {
    std::uint16_t v = 0;
    if (modbus_read_registers(ctx_, addr, 1, &v) != 1) throw std::runtime_error(std::string("read: ") + modbus_strerror(errno));
    return v;
  }
  float read_f32(int addr) {
    std::uint16_t v[2];
    if (modbus_read_registers(ctx_, addr, 2, v) != 2) throw std::runtime_error(std::string("read: ") + modbus_strerror(errno));
    return wire::decode_f32({v[0], v[1]}, kOrder);
  }
  /// One FC16 command write of +0..+10. Returns 0 or the errno.
  int command(int axis, Mode mode, std::uint16_t control, float target = 0.0f, float rate = 0.0f,
              float velocity = 0.0f, float accel = 0.0f) {
    std::uint16_t w[reg::kWritableEnd];
    auto put = [&](int at, float v) {
      const auto p = wire::encode_f32(v, kOrder);
      w[at] = p[0];
      w[at + 1] = p[1];
    };
    put(reg::kTarget, target);
    put(reg::kVelocity, velocity);
    put(reg::kAcceleration, accel);
    put(reg::kRateDemand, rate);
    w[reg::kMode] = static_cast<std::uint16_t>(mode);
    w[reg::kControl] = control;
    w[reg::kCommandSeq] = ++seq_[axis];
    return write_block(axis, w);
  }
  int write_block(int axis, const std::uint16_t* w) {
    return modbus_write_registers(ctx_, reg::axis_base(axis), reg::kWritableEnd, w) == reg::kWritableEnd ? 0 : errno;
  }
  std::uint16_t seq(int axis) const { return seq_[axis]; }
  std::uint16_t status(int axis) { return read(reg::axis_base(axis) + reg::kStatus); }
  bool wait_for(const std::function<bool()>& done) { return test::wait_for(done); }
  void home(int axis) {
    ASSERT_EQ(command(axis, Mode::Home, ctl::kEnable | ctl::kExecute), 0);
    ASSERT_TRUE(wait_for([&] { return (status(axis) & st::kHomed) != 0; }));
  }

 private:
  modbus_t* ctx_ = nullptr;
  bool connected_ = false;
  std::array<std::uint16_t, 3> seq_{};
};

std::vector<std::string> fast_args(std::vector<std::string> extra = {}) {
  return test::fast_sim_args(100, 5, std::move(extra));
}

/// fogcal-sim and a Modbus TCP client connected to it (a 1 s response timeout).
class ConnectedSimStand : public ::testing::Test {
 protected:
  void SetUp() override { ASSERT_TRUE(stand.connected()); }
  test::SimProcess sim{fast_args()};
  Stand stand{sim.endpoints["modbus_tcp"]};
};


TEST_F(ConnectedSimStand, MagicVersionAxesAndCleanExitOnSigterm) {
  std::uint16_t g[4];
  ASSERT_EQ(modbus_read_registers(stand.ctx(), 0, 4, g), 4);
  EXPECT_EQ(g[0], 0xF0CA);
  EXPECT_EQ(g[1], 1);
  EXPECT_EQ(g[2], 3);
  EXPECT_EQ(g[3], 0);
  const std::uint16_t hb = stand.read(reg::kHeartbeat);
  std::this_thread::sleep_for(std::chrono::milliseconds(250));
  EXPECT_GE(static_cast<std::uint16_t>(stand.read(reg::kHeartbeat) - hb), 2);
  // Outside the map.
  std::uint16_t v;
  EXPECT_EQ(modbus_read_registers(stand.ctx(), 50, 1, &v), -1);
  EXPECT_EQ(errno, EMBXILADD);
  EXPECT_EQ(sim.terminate(), 0);
}

// The control port's commands come from one table: `help` lists it, and docs/turntable-modbus.md's
// table of commands has exactly the same rows (name and arguments), in the same order.
TEST(SimControl, HelpListsTheCommandTableWhichTheDocsShow) {
  test::SimProcess sim(fast_args());
  const std::string reply = sim.control("help");
  ASSERT_EQ(reply.rfind("ok [", 0), 0u) << reply;
  const auto commands = nlohmann::json::parse(reply.substr(3));
  std::vector<std::string> listed;
  for (const auto& c : commands) {
    const std::string args = c["arguments"];
    std::string row = "`";  // (appends: GCC 12 warns falsely on "literal" + std::string chains)
    row.append(c["name"].get<std::string>()).append(args.empty() ? "" : " ").append(args).append("`");
    listed.push_back(row);
    EXPECT_FALSE(c["effect"].get<std::string>().empty()) << c.dump();
  }
  ASSERT_GE(listed.size(), 16u);
  EXPECT_EQ(listed.front(), "`help`");
  std::ifstream doc(std::string(FOGCAL_SOURCE_DIR) + "/docs/turntable-modbus.md");
  ASSERT_TRUE(doc);
  std::vector<std::string> documented;
  bool in_table = false;
  for (std::string line; std::getline(doc, line);) {
    if (line.rfind("| command | effect |", 0) == 0) in_table = true;
    else if (in_table && line.rfind("| `", 0) == 0) documented.push_back(line.substr(2, line.find(" |", 2) - 2));
    else if (in_table && line.rfind("|---", 0) != 0) in_table = false;
  }
  EXPECT_EQ(documented, listed);
  EXPECT_EQ(sim.control("bogus 1"), "error unknown command 'bogus' (help lists the commands)");
  EXPECT_EQ(sim.control("modbus-delay x").rfind("error modbus-delay: ", 0), 0u);
  EXPECT_EQ(sim.control("fault 7 3").rfind("error fault: expected an axis", 0), 0u);
}

TEST_F(ConnectedSimStand, HomeMoveInPositionAndAckLatency) {
  const int ax = 1;
  const int base = reg::axis_base(ax);
  // Not homed: a position command is refused and not acknowledged.
  EXPECT_EQ(stand.command(ax, Mode::Position, ctl::kEnable | ctl::kExecute, 45.0f), EMBXSFAIL);
  EXPECT_EQ(stand.read(base + reg::kCommandAck), 0);
  stand.home(ax);
  const auto t0 = Clock::now();
  ASSERT_EQ(stand.command(ax, Mode::Position, ctl::kEnable | ctl::kExecute, 45.0f), 0);
  const auto ack_latency = Clock::now() - t0;
  EXPECT_EQ(stand.read(base + reg::kCommandAck), stand.seq(ax));
  EXPECT_TRUE(stand.status(ax) & st::kMoving);
  EXPECT_FALSE(stand.status(ax) & st::kInPosition);
  ASSERT_TRUE(stand.wait_for([&] { return (stand.status(ax) & st::kInPosition) != 0; }));
  const auto settle = Clock::now() - t0;
  const float pos = stand.read_f32(base + reg::kActualPosition);
  EXPECT_NEAR(pos, 45.0, 30.0 / 3600.0);  // in-position window
  // 45° at 20°/s, 20°/s² takes 3.25 s + 0.2 s settling: 34.5 ms of wall time at ×100.
  EXPECT_GT(settle, std::chrono::milliseconds(30));
  std::printf("command-to-ack %.2f ms, command-to-in-position %.1f ms (x100)\n",
              std::chrono::duration<double, std::milli>(ack_latency).count(),
              std::chrono::duration<double, std::milli>(settle).count());
  // Raw encoder agrees with the position.
  std::uint16_t e[2];
  ASSERT_EQ(modbus_read_registers(stand.ctx(), base + reg::kEncoderCounts, 2, e), 2);
  const double cpr = static_cast<double>(1u << 24);
  EXPECT_NEAR(wire::decode_i32({e[0], e[1]}, kOrder) / cpr * 360.0, pos, 1e-3);
}

TEST_F(ConnectedSimStand, BadTargetsAreIllegalDataValue) {
  stand.home(1);
  const std::uint16_t ack = stand.read(reg::axis_base(1) + reg::kCommandAck);
  EXPECT_EQ(stand.command(1, Mode::Position, ctl::kEnable | ctl::kExecute, 500.0f), EMBXILVAL);
  EXPECT_EQ(stand.command(1, Mode::Position, ctl::kEnable | ctl::kExecute, std::numeric_limits<float>::quiet_NaN()),
            EMBXILVAL);
  EXPECT_EQ(stand.command(1, Mode::Position, ctl::kEnable | ctl::kExecute, std::numeric_limits<float>::infinity()),
            EMBXILVAL);
  EXPECT_EQ(stand.command(1, Mode::Rate, ctl::kEnable | ctl::kExecute, 0.0f, 1000.0f), EMBXILVAL);
  EXPECT_EQ(stand.read(reg::axis_base(1) + reg::kCommandAck), ack);
  EXPECT_FALSE(stand.status(1) & st::kMoving);
  // Half a 32-bit pair, a read-only register: ILLEGAL DATA ADDRESS.
  EXPECT_EQ(modbus_write_register(stand.ctx(), reg::axis_base(1) + reg::kTarget, 0x4000), -1);
  EXPECT_EQ(errno, EMBXILADD);
  EXPECT_EQ(modbus_write_register(stand.ctx(), reg::axis_base(1) + reg::kStatus, 0), -1);
  EXPECT_EQ(errno, EMBXILADD);
}

TEST_F(ConnectedSimStand, RateModeTurnsAtTheDemandedRate) {
  stand.home(0);
  ASSERT_EQ(stand.command(0, Mode::Rate, ctl::kEnable | ctl::kExecute, 0.0f, -10.0f), 0);
  ASSERT_TRUE(stand.wait_for([&] { return (stand.status(0) & st::kRateStable) != 0; }));
  EXPECT_NEAR(stand.read_f32(reg::axis_base(0) + reg::kActualVelocity), -10.0, 1e-4);
  const float p0 = stand.read_f32(reg::axis_base(0) + reg::kActualPosition);
  std::this_thread::sleep_for(std::chrono::milliseconds(100));  // 10 s of stand time
  const float p1 = stand.read_f32(reg::axis_base(0) + reg::kActualPosition);
  EXPECT_LT(p1 - p0, -50.0);  // about -100° (the wall clock is not exact)
  ASSERT_EQ(stand.command(0, Mode::Rate, ctl::kEnable | ctl::kStop), 0);
  ASSERT_TRUE(stand.wait_for([&] { return (stand.status(0) & st::kMoving) == 0; }));
  EXPECT_EQ(stand.read_f32(reg::axis_base(0) + reg::kActualVelocity), 0.0f);
}

TEST(SimModbus, RetryAfterTimeoutNeverStartsTwice) {
  test::SimProcess sim(fast_args());
  Stand stand(sim.endpoints["modbus_tcp"], 0.2);
  ASSERT_TRUE(stand.connected());
  stand.home(0);
  ASSERT_EQ(sim.control("modbus-delay 500 1"), "ok");
  std::uint16_t w[reg::kWritableEnd] = {};
  const auto t = wire::encode_f32(30.0f, kOrder);
  w[reg::kTarget] = t[0];
  w[reg::kTarget + 1] = t[1];
  w[reg::kMode] = static_cast<std::uint16_t>(Mode::Position);
  w[reg::kControl] = ctl::kEnable | ctl::kExecute;
  w[reg::kCommandSeq] = 7;
  EXPECT_EQ(stand.write_block(0, w), ETIMEDOUT);
  std::this_thread::sleep_for(std::chrono::milliseconds(400));  // the late reply goes to the old socket
  stand.reconnect();  // after a timeout: reconnect (or flush) before the next request
  ASSERT_TRUE(stand.connected());
  // The command was accepted once; the retry with the same number is a no-op.
  EXPECT_EQ(stand.read(reg::axis_base(0) + reg::kCommandAck), 7);
  ASSERT_TRUE(stand.wait_for([&] { return (stand.status(0) & st::kInPosition) != 0; }));
  EXPECT_EQ(stand.write_block(0, w), 0);
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  EXPECT_EQ(stand.status(0) & (st::kMoving | st::kInPosition), st::kInPosition);
  EXPECT_EQ(sim.status()["modbus_delayed"], 1);
}

TEST(SimModbus, DroppedReplyAndDisconnect) {
  test::SimProcess sim(fast_args());
  Stand stand(sim.endpoints["modbus_tcp"], 0.2);
  ASSERT_TRUE(stand.connected());
  ASSERT_EQ(sim.control("modbus-drop 2"), "ok");
  std::uint16_t v;
  EXPECT_EQ(modbus_read_registers(stand.ctx(), 0, 1, &v), -1);
  EXPECT_EQ(errno, ETIMEDOUT);
  modbus_flush(stand.ctx());
  // A dropped write is not applied either (the request never reached the controller).
  EXPECT_EQ(modbus_write_register(stand.ctx(), reg::kWatchdogMs, 1234), -1);
  EXPECT_EQ(errno, ETIMEDOUT);
  modbus_flush(stand.ctx());
  EXPECT_EQ(stand.read(reg::kWatchdogMs), 0);
  EXPECT_EQ(stand.read(0), 0xF0CA);
  EXPECT_EQ(sim.status()["modbus_dropped"], 2);
  ASSERT_EQ(sim.control("modbus-disconnect"), "ok");
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  EXPECT_EQ(modbus_read_registers(stand.ctx(), 0, 1, &v), -1);
  stand.reconnect();
  ASSERT_TRUE(stand.connected());
  EXPECT_EQ(stand.read(0), 0xF0CA);
}

TEST(SimModbus, ServerRestartLosesHoming) {
  test::SimProcess sim(fast_args());
  Stand stand(sim.endpoints["modbus_tcp"], 0.3);
  ASSERT_TRUE(stand.connected());
  stand.home(2);
  std::this_thread::sleep_for(std::chrono::milliseconds(600));
  const std::uint16_t hb = stand.read(reg::kHeartbeat);
  ASSERT_EQ(sim.control("modbus-restart 200"), "ok");
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  std::uint16_t v;
  EXPECT_EQ(modbus_read_registers(stand.ctx(), 0, 1, &v), -1);  // connection gone
  std::this_thread::sleep_for(std::chrono::milliseconds(250));
  stand.reconnect();
  ASSERT_TRUE(stand.connected());
  EXPECT_LT(stand.read(reg::kHeartbeat), hb);
  const std::uint16_t s = stand.status(2);
  EXPECT_FALSE(s & st::kHomed);
  EXPECT_FALSE(s & st::kEnabled);
  EXPECT_EQ(stand.command(2, Mode::Position, ctl::kEnable | ctl::kExecute, 10.0f), EMBXSFAIL);
}

TEST_F(ConnectedSimStand, LatchedFaultUntilReset) {
  stand.home(0);
  ASSERT_EQ(sim.control("fault 0 17"), "ok");
  EXPECT_TRUE(stand.status(0) & st::kFault);
  EXPECT_FALSE(stand.status(0) & st::kEnabled);
  EXPECT_EQ(stand.read(reg::axis_base(0) + reg::kFaultCode), 17);
  EXPECT_EQ(stand.command(0, Mode::Position, ctl::kEnable | ctl::kExecute, 10.0f), EMBXSFAIL);
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  EXPECT_EQ(stand.read(reg::axis_base(0) + reg::kFaultCode), 17);  // still latched
  ASSERT_EQ(stand.command(0, Mode::Position, ctl::kEnable | ctl::kFaultReset), 0);
  EXPECT_EQ(stand.read(reg::axis_base(0) + reg::kFaultCode), 0);
  EXPECT_EQ(stand.command(0, Mode::Position, ctl::kEnable | ctl::kExecute, 10.0f), 0);
}

TEST_F(ConnectedSimStand, EStopLatchedUntilCleared) {
  stand.home(0);
  ASSERT_EQ(stand.command(0, Mode::Rate, ctl::kEnable | ctl::kExecute, 0.0f, 15.0f), 0);
  ASSERT_EQ(sim.control("estop"), "ok");
  EXPECT_TRUE(stand.status(0) & st::kEStop);
  EXPECT_TRUE(stand.read(reg::kGlobalStatus) & wire::stand::global_status::kEStop);
  ASSERT_TRUE(stand.wait_for([&] { return (stand.status(0) & st::kMoving) == 0; }));
  EXPECT_EQ(stand.command(0, Mode::Rate, ctl::kEnable | ctl::kFaultReset | ctl::kExecute, 0.0f, 5.0f), EMBXSFAIL);
  ASSERT_EQ(modbus_write_register(stand.ctx(), reg::kGlobalCommand, 2), 1);  // e-stop reset
  EXPECT_FALSE(stand.status(0) & st::kEStop);
  EXPECT_EQ(stand.command(0, Mode::Rate, ctl::kEnable | ctl::kExecute, 0.0f, 5.0f), 0);
  // The e-stop by Modbus global command too.
  ASSERT_EQ(modbus_write_register(stand.ctx(), reg::kGlobalCommand, 1), 1);
  EXPECT_TRUE(stand.status(0) & st::kEStop);
  EXPECT_EQ(stand.read(reg::axis_base(0) + reg::kFaultCode), 4);
}

TEST_F(ConnectedSimStand, MoveThatNeverSettlesFaults) {
  stand.home(1);
  ASSERT_EQ(sim.control("no-settle 1"), "ok");
  ASSERT_EQ(stand.command(1, Mode::Position, ctl::kEnable | ctl::kExecute, 20.0f), 0);
  ASSERT_TRUE(stand.wait_for([&] { return (stand.status(1) & st::kFault) != 0; }));
  EXPECT_EQ(stand.read(reg::axis_base(1) + reg::kFaultCode), 1);
  EXPECT_FALSE(stand.status(1) & st::kInPosition);
  EXPECT_GT(std::abs(stand.read_f32(reg::axis_base(1) + reg::kActualPosition) - 20.0f), 30.0 / 3600.0);
}

TEST_F(ConnectedSimStand, WatchdogQuickStops) {
  stand.home(0);
  ASSERT_EQ(modbus_write_register(stand.ctx(), reg::kWatchdogMs, 150), 1);
  ASSERT_EQ(stand.command(0, Mode::Rate, ctl::kEnable | ctl::kExecute, 0.0f, 10.0f), 0);
  for (int i = 0; i < 5; ++i) {  // fed: keeps turning
    std::this_thread::sleep_for(std::chrono::milliseconds(60));
    ASSERT_EQ(modbus_write_register(stand.ctx(), reg::kWatchdogKick, static_cast<std::uint16_t>(i)), 1);
  }
  EXPECT_FALSE(stand.status(0) & st::kWatchdogTripped);
  EXPECT_TRUE(stand.status(0) & st::kMoving);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // starved
  const std::uint16_t s = stand.status(0);
  EXPECT_TRUE(s & st::kWatchdogTripped);
  EXPECT_TRUE(s & st::kFault);
  EXPECT_FALSE(s & st::kEnabled);
  EXPECT_EQ(stand.read(reg::axis_base(0) + reg::kFaultCode), 3);
  ASSERT_TRUE(stand.wait_for([&] { return (stand.status(0) & st::kMoving) == 0; }));
}

TEST(SimModbus, SeveralClientsAtOnce) {
  test::SimProcess sim(fast_args());
  std::vector<std::unique_ptr<Stand>> clients;
  for (int i = 0; i < 4; ++i) clients.push_back(std::make_unique<Stand>(sim.endpoints["modbus_tcp"].get<std::string>()));
  std::vector<std::jthread> threads;
  std::atomic<int> good{0};
  for (auto& c : clients)
    threads.emplace_back([&] {
      for (int k = 0; k < 50; ++k)
        if (c->read(0) == 0xF0CA) ++good;
    });
  threads.clear();
  EXPECT_EQ(good, 200);
}

TEST(SimModbus, RtuOnPty) {
  test::SimProcess sim(fast_args());
  const std::string path = sim.endpoints["modbus_rtu"];
  Stand stand(modbus_new_rtu(path.c_str(), 115200, 'N', 8, 1));
  ASSERT_TRUE(stand.connected());
  EXPECT_EQ(stand.read(0), 0xF0CA);
  stand.home(0);
  ASSERT_EQ(stand.command(0, Mode::Position, ctl::kEnable | ctl::kExecute, -12.5f), 0);
  ASSERT_TRUE(stand.wait_for([&] { return (stand.status(0) & st::kInPosition) != 0; }));
  EXPECT_NEAR(stand.read_f32(reg::axis_base(0) + reg::kActualPosition), -12.5, 30.0 / 3600.0);
  EXPECT_EQ(stand.command(0, Mode::Position, ctl::kEnable | ctl::kExecute, 1e9f), EMBXILVAL);
}

TEST(SimModbus, OtherWordOrder) {
  test::SimProcess sim(fast_args({"--word-order", "CDAB"}));
  Stand stand(sim.endpoints["modbus_tcp"]);
  ASSERT_TRUE(stand.connected());
  EXPECT_EQ(stand.read(reg::kWordOrder), 1);
  std::uint16_t v[2];
  ASSERT_EQ(modbus_read_registers(stand.ctx(), reg::axis_base(1) + reg::kSoftLimitMax, 2, v), 2);
  EXPECT_EQ(wire::decode_f32({v[0], v[1]}, wire::WordOrder::CDAB), 190.0f);
}

// A late reply is late for its own connection only: another client is answered at once, the
// probe keeps streaming and the world clock keeps running meanwhile.
TEST(SimModbus, ALateReplyDelaysOnlyItsOwnConnection) {
  test::SimProcess sim(fast_args());
  Stand slow(sim.endpoints["modbus_tcp"], 2.0), quick(sim.endpoints["modbus_tcp"], 0.2);
  ASSERT_TRUE(slow.connected() && quick.connected());
  test::Link probe_link(test::connect_tcp(sim.endpoints["probe_tcp"]));
  ASSERT_TRUE(probe_link.next_frame());
  ASSERT_EQ(sim.control("modbus-delay 600 1"), "ok");
  const double world0 = sim.status()["time"];
  std::atomic<bool> done{false};
  std::uint16_t slow_value = 0;
  Clock::duration slow_took{};
  std::jthread slow_client([&] {
    const auto t = Clock::now();
    slow_value = slow.read(0);
    slow_took = Clock::now() - t;
    done = true;
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(50));  // the slow request is in
  int quick_reads = 0, frames = 0;
  Clock::duration worst{};
  while (!done) {
    const auto t = Clock::now();
    ASSERT_EQ(quick.read(0), 0xF0CA);
    worst = std::max(worst, Clock::now() - t);
    ++quick_reads;
    while (probe_link.next_frame(0)) ++frames;
    if (!done) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  slow_client.join();
  EXPECT_EQ(slow_value, 0xF0CA);
  EXPECT_GE(slow_took, std::chrono::milliseconds(590));
  EXPECT_GT(quick_reads, 10);                            // ~550 ms of 10 ms rounds
  EXPECT_LT(worst, std::chrono::milliseconds(300));      // none waited ~550 ms for the slow one
  EXPECT_GT(frames, 200);                                // 550 ms at x100 and 10 Hz: ~550 frames
  EXPECT_EQ(probe_link.decoder.stats().sequence_gaps, 0u);
  EXPECT_GT(sim.status()["time"].get<double>() - world0, 40.0);  // 600 ms at x100 is 60 s
  EXPECT_EQ(sim.status()["modbus_delayed"], 1);
}

// The RTU line is a connection of its own: a late reply there does not hold up TCP clients.
TEST(SimModbus, ALateReplyOnTheRtuLineDelaysOnlyTheLine) {
  test::SimProcess sim(fast_args());
  const std::string path = sim.endpoints["modbus_rtu"];
  Stand line(modbus_new_rtu(path.c_str(), 115200, 'N', 8, 1)), tcp(sim.endpoints["modbus_tcp"], 0.2);
  ASSERT_TRUE(line.connected() && tcp.connected());
  EXPECT_EQ(line.read(0), 0xF0CA);
  line.set_timeout(2.0);
  ASSERT_EQ(sim.control("modbus-delay 600 1"), "ok");
  std::atomic<bool> done{false};
  Clock::duration line_took{};
  std::uint16_t line_value = 0;
  std::jthread slow([&] {
    const auto t = Clock::now();
    line_value = line.read(reg::kAxisCount);
    line_took = Clock::now() - t;
    done = true;
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  int reads = 0;
  while (!done) {
    const auto t = Clock::now();
    ASSERT_EQ(tcp.read(0), 0xF0CA);
    EXPECT_LT(Clock::now() - t, std::chrono::milliseconds(300));  // not ~550 ms behind the line
    ++reads;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  slow.join();
  EXPECT_EQ(line_value, 3);
  EXPECT_GE(line_took, std::chrono::milliseconds(590));
  EXPECT_GT(reads, 10);
  EXPECT_EQ(line.read(0), 0xF0CA);  // and the line answers promptly again
}

// Faults given on the command line act from the start; a bad one is a one-line error and exit 2.
TEST(SimModbus, FaultsFromTheCommandLine) {
  {
    test::SimProcess sim(fast_args({"--fault", "modbus-drop 1", "--fault", "estop"}));
    Stand stand(sim.endpoints["modbus_tcp"], 0.2);
    ASSERT_TRUE(stand.connected());
    std::uint16_t v;
    EXPECT_EQ(modbus_read_registers(stand.ctx(), 0, 1, &v), -1);
    EXPECT_EQ(errno, ETIMEDOUT);
    modbus_flush(stand.ctx());
    EXPECT_EQ(stand.read(reg::kGlobalStatus) & wire::stand::global_status::kEStop, wire::stand::global_status::kEStop);
  }
  const std::string cmd = std::string(FOGCAL_SIM_PATH) + " --fault 'probe-corrupt 2' 2>&1";
  FILE* p = ::popen(cmd.c_str(), "r");
  ASSERT_NE(p, nullptr);
  std::string out;
  char buf[256];
  while (std::fgets(buf, sizeof buf, p)) out += buf;
  const int status = ::pclose(p);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 2);
  EXPECT_EQ(out, "fogcal-sim: --fault 'probe-corrupt 2': error probe-corrupt: expected a rate 0..1\n");
}

struct TimeScaleRun {
  std::int32_t homed_counts = 0, turned_counts = 0;
  std::array<std::int64_t, 6> dwell{}, turn{};  // gyro x y z, accel x y z summed over the windows
  std::array<std::int32_t, 6> last{};            // the turn window's last frame (at rest again)
};

std::int32_t encoder_counts(Stand& stand, int axis) {
  std::uint16_t e[2];
  if (modbus_read_registers(stand.ctx(), reg::axis_base(axis) + reg::kEncoderCounts, 2, e) != 2) return 0;
  return wire::decode_i32({e[0], e[1]}, kOrder);
}

// Sums over `n` output frames (0.1 s) from world time `t` (s): from the first period that starts
// at or after t, or with `from_period_of_t` from the period that holds t (t is a base-frame
// boundary, not an output-period one; a move commanded after t starts in that period).
void sum_frames_after(test::Link& link, double t, int n, std::array<std::int64_t, 6>& sum,
                      std::array<std::int32_t, 6>* last = nullptr, bool from_period_of_t = false) {
  int taken = 0;
  while (taken < n) {
    auto f = link.next_frame(5000);
    ASSERT_TRUE(f) << "frames stopped after " << taken;
    const double end = static_cast<double>(f->time_us) * 1e-6;
    if (from_period_of_t ? end <= t + 1e-9 : end - 0.1 < t - 1e-9) continue;
    for (int i = 0; i < 3; ++i) sum[i] += f->gyro[i], sum[3 + i] += f->accel[i];
    if (last)
      for (int i = 0; i < 3; ++i) (*last)[i] = f->gyro[i], (*last)[3 + i] = f->accel[i];
    ++taken;
  }
}

TimeScaleRun run_at_time_scale(const std::string& scale) {
  TimeScaleRun r;
  test::SimProcess sim({"--time-scale", scale, "--noise", "none", "--seed", "5"});
  Stand stand(sim.endpoints["modbus_tcp"]);
  test::Link link(test::connect_tcp(sim.endpoints["probe_tcp"]));
  EXPECT_TRUE(stand.connected() && link.ok());
  stand.home(0);
  EXPECT_TRUE(stand.wait_for([&] { return (stand.status(0) & st::kMoving) == 0; }));
  r.homed_counts = encoder_counts(stand, 0);
  // A static dwell of 100 frames (10 s), all after the homing ended.
  sum_frames_after(link, sim.status()["time"], 100, r.dwell);
  // A +360° position move (19 s at 20°/s, 20°/s²) inside an 800-frame window that starts before
  // it (80 s: room for the command's latency, 60 s of stand time at x200).
  const double t_turn = sim.status()["time"];
  EXPECT_EQ(stand.command(0, Mode::Position, ctl::kEnable | ctl::kExecute, 360.0f), 0);
  sum_frames_after(link, t_turn, 800, r.turn, &r.last, true);
  EXPECT_TRUE(stand.status(0) & st::kInPosition);
  r.turned_counts = encoder_counts(stand, 0);
  return r;
}

// The same moves and acquisition at x20 and x200 give the same encoder readings and the same
// frame sums: frames integrate whole sample periods, so when a command lands in wall time only
// shifts a turn inside a window, never changes what the window holds. Tolerance: the output is
// whole counts with the remainder carried, so a window's sum is within 1 count of the integral
// (< 1 count each end, the same integral in both runs); the encoder is deterministic (same seed,
// same draws of the positioning error).
TEST(SimModbus, ResultsDoNotDependOnTheTimeScale) {
  const TimeScaleRun slow = run_at_time_scale("20");
  const TimeScaleRun fast = run_at_time_scale("200");
  EXPECT_EQ(slow.homed_counts, fast.homed_counts);
  EXPECT_EQ(slow.turned_counts, fast.turned_counts);
  // One turn: two stops, each within the positioning error (10" = 129 counts of 2^24 per turn).
  EXPECT_NEAR(fast.turned_counts - fast.homed_counts, 1 << 24, 260);
  for (int i = 0; i < 6; ++i) {
    EXPECT_LE(std::abs(slow.dwell[i] - fast.dwell[i]), 1) << "dwell channel " << i;
    EXPECT_LE(std::abs(slow.turn[i] - fast.turn[i]), 1) << "turn channel " << i;
  }
  // The window held the whole turn: at rest at its end (the last frame like a dwell frame), and
  // the tool-axis gyro saw 360° (10 counts per arcsec, scale errors ~100 ppm) beyond earth rate.
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(fast.last[i], static_cast<double>(fast.dwell[i]) / 100.0, 2.0) << "gyro " << i;
  const double turn_z = static_cast<double>(fast.turn[2]) - 8.0 * static_cast<double>(fast.dwell[2]);
  EXPECT_NEAR(std::abs(turn_z), 360.0 * 3600.0 * 10.0, 360.0 * 3600.0 * 10.0 * 2e-3);
}

}  // namespace
}  // namespace fogcal
