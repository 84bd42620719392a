// bench::ProbeLink over TCP and serial (the simulator's pty, and a pty of the test's own) with
// the probe faults of fogcal-sim: corruption, stall, disconnect, hang-up.
#include <gtest/gtest.h>
#include <pty.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <memory>
#include <thread>

#include "fogcal/bench/probe_link.hpp"
#include "sim_process.hpp"

namespace fogcal {
namespace {

namespace probe = wire::probe;
using bench::ProbeLinkError;
using Kind = ProbeLinkError::Kind;
using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

std::vector<std::string> fast_args(std::vector<std::string> extra = {}) {
  return test::fast_sim_args(50, 9, std::move(extra));
}

std::string tcp_uri(test::SimProcess& sim) { return "tcp://" + sim.endpoints["probe_tcp"].get<std::string>(); }

/// At rest with no noise, 10 Hz: about 1 g = 1e4 counts per period, 25 °C, the probe's clock.
void expect_intact(const probe::DataFrame& f) {
  const double g = std::sqrt(double(f.accel[0]) * f.accel[0] + double(f.accel[1]) * f.accel[1] +
                             double(f.accel[2]) * f.accel[2]);
  EXPECT_NEAR(g, 1.0e4, 20.0);
  EXPECT_EQ(f.gyro_temperature_cdeg, 2500);
  EXPECT_EQ(f.time_us % 100000u, 0u);
}

TEST(ProbeLink, TcpIdentifyRateAndNothingLostAroundCommands) {
  test::SimProcess sim(fast_args());
  auto link = bench::make_probe_link(tcp_uri(sim));
  EXPECT_EQ(link->describe(), tcp_uri(sim));
  link->open();
  auto first = link->next_frame(2000ms);
  ASSERT_TRUE(first);
  std::uint32_t expected = first->sequence + 1;
  auto take = [&](int n) {
    for (int k = 0; k < n; ++k) {
      auto f = link->next_frame(2000ms);
      ASSERT_TRUE(f);
      EXPECT_EQ(f->sequence, expected++);
      expect_intact(*f);
    }
  };
  take(5);
  for (int k = 0; k < 5; ++k) {  // frames that come while an Identity is awaited are kept
    const auto id = link->identify(1000ms);
    EXPECT_EQ(id.serial_number, "SIM-9");
    EXPECT_EQ(id.base_rate_hz, 50);
    EXPECT_EQ(id.sample_rate_hz, 10);
    take(3);
  }
  EXPECT_EQ(link->stats().sequence_gaps, 0u);
  EXPECT_EQ(link->stats().crc_errors, 0u);
  try {
    link->set_rate(7, 1000ms);
    ADD_FAILURE() << "7 Hz does not divide 50 Hz";
  } catch (const ProbeLinkError& e) {
    EXPECT_EQ(e.kind(), Kind::Refused);
    EXPECT_NE(std::string(e.what()).find("SetRate 7 Hz: BadValue"), std::string::npos) << e.what();
  }
  link->set_rate(25, 1000ms);
  auto a = link->next_frame(1000ms);
  for (int k = 0; k < 10; ++k) a = link->next_frame(1000ms);  // past frames of the old rate
  auto b = link->next_frame(1000ms);
  ASSERT_TRUE(a && b);
  EXPECT_EQ(b->time_us - a->time_us, 40000u);
}

TEST(ProbeLink, SerialOnTheSimulatorsPtyStopStartAndHangUp) {
  auto sim = std::make_unique<test::SimProcess>(fast_args());
  auto link = bench::make_probe_link("serial://" + sim->endpoints["probe_tty"].get<std::string>() +
                                     "?baud=115200&parity=none");
  link->open();
  ASSERT_TRUE(link->next_frame(2000ms));
  link->stop_stream(1000ms);
  while (link->next_frame(0ms)) {  // frames kept from before the Ack
  }
  EXPECT_FALSE(link->next_frame(300ms));  // stopped: a stall, not an error
  link->start_stream(1000ms);
  auto f = link->next_frame(2000ms);
  ASSERT_TRUE(f);
  for (int k = 0; k < 5; ++k) ASSERT_TRUE(link->next_frame(2000ms));
  EXPECT_EQ(link->stats().sequence_gaps, 0u);  // the decoder forgot the sequence at the start
  ASSERT_EQ(sim->terminate(), 0);  // the pty's master closes: hang-up
  try {
    while (link->next_frame(2000ms)) {
    }
    ADD_FAILURE() << "no ConnectionLost after the hang-up";
  } catch (const ProbeLinkError& e) {
    EXPECT_EQ(e.kind(), Kind::ConnectionLost) << e.what();
  }
}

TEST(ProbeLink, CorruptedFramesAreCountedNeverDecoded) {
  test::SimProcess sim({"--time-scale", "100", "--noise", "none", "--seed", "9"});
  auto link = bench::make_probe_link(tcp_uri(sim));
  link->open();
  link->stop_stream(1000ms);
  while (link->next_frame(100ms)) {
  }
  ASSERT_EQ(sim.control("probe-corrupt 0.2"), "ok");
  const auto before = sim.status();
  const auto crc_before = link->stats().crc_errors;
  link->start_stream(1000ms);
  std::vector<probe::DataFrame> frames;
  while (frames.size() < 300) {
    auto f = link->next_frame(2000ms);
    ASSERT_TRUE(f);
    frames.push_back(*f);
  }
  link->stop_stream(1000ms);
  while (auto f = link->next_frame(200ms)) frames.push_back(*f);
  const auto after = sim.status();
  const auto sent = after["frames_sent"].get<std::uint64_t>() - before["frames_sent"].get<std::uint64_t>();
  const auto corrupted =
      after["frames_corrupted"].get<std::uint64_t>() - before["frames_corrupted"].get<std::uint64_t>();
  EXPECT_GT(corrupted, 20u);
  EXPECT_EQ(frames.size() + corrupted, sent);
  EXPECT_GE(link->stats().crc_errors - crc_before, corrupted);
  for (const auto& f : frames) expect_intact(f);
  EXPECT_GT(link->stats().frames_missing, 0u);
}

/// fogcal-sim and a link to its probe over TCP, open and streaming (a first frame received).
class StreamingProbeLink : public ::testing::Test {
 protected:
  void SetUp() override {
    link->open();
    ASSERT_TRUE(link->next_frame(2000ms));
  }
  test::SimProcess sim{fast_args()};
  std::unique_ptr<bench::ProbeLink> link = bench::make_probe_link(tcp_uri(sim));
};

TEST_F(StreamingProbeLink, StallIsNulloptThenAGap) {
  ASSERT_EQ(sim.control("probe-stall 500"), "ok");
  bool stalled = false;
  const auto t0 = Clock::now();
  while (Clock::now() - t0 < 2s && !stalled) stalled = !link->next_frame(150ms);
  EXPECT_TRUE(stalled);
  ASSERT_TRUE(link->next_frame(2000ms));  // it comes back
  EXPECT_EQ(link->stats().sequence_gaps, 1u);
  EXPECT_GT(link->stats().frames_missing, 100u);  // ~500 ms at x50 and 10 Hz: ~250 periods
}

TEST_F(StreamingProbeLink, DisconnectIsConnectionLostThenReopen) {
  ASSERT_EQ(sim.control("probe-disconnect"), "ok");
  try {
    while (link->next_frame(2000ms)) {
    }
    ADD_FAILURE() << "no ConnectionLost";
  } catch (const ProbeLinkError& e) {
    EXPECT_EQ(e.kind(), Kind::ConnectionLost);
  }
  EXPECT_THROW(link->identify(100ms), ProbeLinkError);  // closed until reopened
  link->open();
  EXPECT_TRUE(link->next_frame(2000ms));
  EXPECT_EQ(link->identify(1000ms).serial_number, "SIM-9");
}

/// A probe of the test's own on a pty: exact control of what comes when.
TEST(ProbeLink, FramesBeforeTheAckAreKeptInOrderAndTimeoutsAreReported) {
  int master = -1, slave = -1;
  char name[256];
  ASSERT_EQ(::openpty(&master, &slave, name, nullptr, nullptr), 0);
  ::close(slave);
  auto link = bench::make_probe_link(std::string("serial://") + name + "?baud=460800&parity=even");
  link->open();
  auto frame = [](std::uint32_t seq) {
    probe::DataFrame f;
    f.sequence = seq;
    f.time_us = 100000ull * (seq + 1);
    f.accel = {0, 0, -10000};
    f.gyro_temperature_cdeg = f.accel_temperature_cdeg = 2500;
    return probe::encode_data(f);
  };
  std::jthread peer([&] {
    probe::StreamDecoder in;
    std::uint8_t buf[256];
    for (;;) {  // wait for the StartStream
      const ssize_t n = ::read(master, buf, sizeof buf);
      if (n <= 0) return;
      in.feed(std::span<const std::uint8_t>(buf, static_cast<std::size_t>(n)));
      if (auto p = in.next()) {
        std::vector<std::uint8_t> out;
        for (std::uint32_t s = 0; s < 3; ++s) {
          auto b = frame(s);
          out.insert(out.end(), b.begin(), b.end());
        }
        out.push_back(0x00);  // line noise
        auto ack = probe::encode_ack(p->type, probe::Result::Ok);
        out.insert(out.end(), ack.begin(), ack.end());
        for (std::uint32_t s = 3; s < 5; ++s) {
          auto b = frame(s);
          out.insert(out.end(), b.begin(), b.end());
        }
        [[maybe_unused]] auto w = ::write(master, out.data(), out.size());
        return;
      }
    }
  });
  link->start_stream(2000ms);
  peer = {};
  for (std::uint32_t s = 0; s < 5; ++s) {
    auto f = link->next_frame(1000ms);
    ASSERT_TRUE(f) << s;
    EXPECT_EQ(f->sequence, s);
  }
  EXPECT_EQ(link->stats().bytes_discarded, 1u);
  EXPECT_FALSE(link->next_frame(50ms));
  // No reply at all: Timeout, after the time asked for.
  const auto t0 = Clock::now();
  try {
    link->identify(200ms);
    ADD_FAILURE() << "no Timeout";
  } catch (const ProbeLinkError& e) {
    EXPECT_EQ(e.kind(), Kind::Timeout);
    EXPECT_NE(std::string(e.what()).find("no reply to Identify within 200 ms"), std::string::npos) << e.what();
  }
  EXPECT_GE(Clock::now() - t0, 190ms);
  ::close(master);  // hang-up
  EXPECT_THROW(
      {
        try {
          link->next_frame(1000ms);
        } catch (const ProbeLinkError& e) {
          EXPECT_EQ(e.kind(), Kind::ConnectionLost);
          throw;
        }
      },
      ProbeLinkError);
}

TEST(ProbeLink, UriErrors) {
  EXPECT_THROW(bench::make_probe_link("rtu:///dev/pts/5?baud=115200"), bench::InputError);
  EXPECT_THROW(bench::make_probe_link("tcp://127.0.0.1"), bench::InputError);
  EXPECT_THROW(bench::make_probe_link("tcp://127.0.0.1:0"), bench::InputError);
  EXPECT_THROW(bench::make_probe_link("serial:///dev/ttyS0?baud=12345"), bench::InputError);
  EXPECT_THROW(bench::make_probe_link("serial:///dev/ttyS0?parity=mark"), bench::InputError);
  EXPECT_THROW(bench::make_probe_link("serial:///dev/ttyS0?speed=9600"), bench::InputError);
  EXPECT_THROW(bench::make_probe_link("udp://127.0.0.1:4001"), bench::InputError);
  try {
    bench::make_probe_link("rtu:///dev/pts/5");
  } catch (const bench::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("rtu:///dev/pts/5"), std::string::npos);
  }
  EXPECT_NO_THROW(bench::make_probe_link("serial:///dev/ttyUSB1?baud=460800&parity=odd"));
  EXPECT_NO_THROW(bench::make_probe_link("serial:///dev/ttyUSB1?baud=9600&parity=E&data=7&stop=2"));
  auto missing = bench::make_probe_link("serial:///dev/does-not-exist");
  try {
    missing->open();
    ADD_FAILURE();
  } catch (const ProbeLinkError& e) {
    EXPECT_EQ(e.kind(), Kind::ConnectionLost);
    EXPECT_NE(std::string(e.what()).find("/dev/does-not-exist"), std::string::npos);
  }
}

}  // namespace
}  // namespace fogcal
