// fogcal-sim's stand over Modbus TCP and RTU, driven with a libmodbus client; fault injection.
#include <gtest/gtest.h>
#include <modbus/modbus.h>

#include <cerrno>
#include <chrono>
#include <cmath>
#include <functional>
#include <limits>

#include "fogcal/wire/stand_registers.hpp"
#include "fogcal/wire/word32.hpp"
#include "sim_process.hpp"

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
  bool wait_for(const std::function<bool()>& done, double timeout_s = 5.0) {
    const auto deadline = Clock::now() + std::chrono::duration<double>(timeout_s);
    while (Clock::now() < deadline) {
      if (done()) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    return false;
  }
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
  std::vector<std::string> a = {"--time-scale", "100", "--noise", "none", "--seed", "5"};
  a.insert(a.end(), extra.begin(), extra.end());
  return a;
}


TEST(SimModbus, MagicVersionAxesAndCleanExitOnSigterm) {
  test::SimProcess sim(fast_args());
  Stand stand(sim.endpoints["modbus_tcp"]);
  ASSERT_TRUE(stand.connected());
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

TEST(SimModbus, HomeMoveInPositionAndAckLatency) {
  test::SimProcess sim(fast_args());
  Stand stand(sim.endpoints["modbus_tcp"]);
  ASSERT_TRUE(stand.connected());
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

TEST(SimModbus, BadTargetsAreIllegalDataValue) {
  test::SimProcess sim(fast_args());
  Stand stand(sim.endpoints["modbus_tcp"]);
  ASSERT_TRUE(stand.connected());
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

TEST(SimModbus, RateModeTurnsAtTheDemandedRate) {
  test::SimProcess sim(fast_args());
  Stand stand(sim.endpoints["modbus_tcp"]);
  ASSERT_TRUE(stand.connected());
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
  ASSERT_EQ(sim.control("modbus-drop 1"), "ok");
  std::uint16_t v;
  EXPECT_EQ(modbus_read_registers(stand.ctx(), 0, 1, &v), -1);
  EXPECT_EQ(errno, ETIMEDOUT);
  modbus_flush(stand.ctx());
  EXPECT_EQ(stand.read(0), 0xF0CA);
  EXPECT_EQ(sim.status()["modbus_dropped"], 1);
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

TEST(SimModbus, LatchedFaultUntilReset) {
  test::SimProcess sim(fast_args());
  Stand stand(sim.endpoints["modbus_tcp"]);
  ASSERT_TRUE(stand.connected());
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

TEST(SimModbus, EStopLatchedUntilCleared) {
  test::SimProcess sim(fast_args());
  Stand stand(sim.endpoints["modbus_tcp"]);
  ASSERT_TRUE(stand.connected());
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

TEST(SimModbus, MoveThatNeverSettlesFaults) {
  test::SimProcess sim(fast_args());
  Stand stand(sim.endpoints["modbus_tcp"]);
  ASSERT_TRUE(stand.connected());
  stand.home(1);
  ASSERT_EQ(sim.control("no-settle 1"), "ok");
  ASSERT_EQ(stand.command(1, Mode::Position, ctl::kEnable | ctl::kExecute, 20.0f), 0);
  ASSERT_TRUE(stand.wait_for([&] { return (stand.status(1) & st::kFault) != 0; }));
  EXPECT_EQ(stand.read(reg::axis_base(1) + reg::kFaultCode), 1);
  EXPECT_FALSE(stand.status(1) & st::kInPosition);
  EXPECT_GT(std::abs(stand.read_f32(reg::axis_base(1) + reg::kActualPosition) - 20.0f), 30.0 / 3600.0);
}

TEST(SimModbus, WatchdogQuickStops) {
  test::SimProcess sim(fast_args());
  Stand stand(sim.endpoints["modbus_tcp"]);
  ASSERT_TRUE(stand.connected());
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

}  // namespace
}  // namespace fogcal
