// fogcal-sim's probe stream over TCP and the pty, decoded with the shared codec; probe faults.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <poll.h>
#include <termios.h>
#include <unistd.h>

#include <chrono>
#include <cmath>

#include "fogcal/wire/probe_protocol.hpp"
#include "sim_process.hpp"

namespace fogcal {
namespace {

namespace probe = wire::probe;
using Clock = std::chrono::steady_clock;

class Link {
 public:
  explicit Link(int fd) : fd_(fd) {}
  ~Link() { if (fd_ >= 0) ::close(fd_); }
  bool ok() const { return fd_ >= 0; }
  void send(const std::vector<std::uint8_t>& bytes) { ASSERT_EQ(::write(fd_, bytes.data(), bytes.size()), static_cast<ssize_t>(bytes.size())); }
  /// Next packet within `timeout_ms`; nullopt on timeout or end of stream (eof() tells).
  std::optional<probe::Packet> next(int timeout_ms = 2000) {
    const auto deadline = Clock::now() + std::chrono::milliseconds(timeout_ms);
    for (;;) {
      if (auto p = decoder.next()) return p;
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now()).count();
      pollfd pfd{fd_, POLLIN, 0};
      if (left <= 0 || ::poll(&pfd, 1, static_cast<int>(left)) <= 0) return std::nullopt;
      std::uint8_t buf[1024];
      const ssize_t n = ::read(fd_, buf, sizeof buf);
      if (n <= 0) {
        eof_ = true;
        return std::nullopt;
      }
      decoder.feed(std::span(buf, static_cast<std::size_t>(n)));
    }
  }
  std::optional<probe::DataFrame> next_frame(int timeout_ms = 2000) {
    while (auto p = next(timeout_ms))
      if (auto f = probe::decode_data(*p)) return f;
    return std::nullopt;
  }
  std::optional<probe::Ack> command(const std::vector<std::uint8_t>& bytes) {
    send(bytes);
    while (auto p = next())
      if (auto a = probe::decode_ack(*p)) return a;
    return std::nullopt;
  }
  bool eof() const { return eof_; }
  probe::StreamDecoder decoder;

 private:
  int fd_;
  bool eof_ = false;
};

std::vector<std::string> fast_args(std::vector<std::string> extra = {}) {
  std::vector<std::string> a = {"--time-scale", "50", "--noise", "none", "--seed", "9"};
  a.insert(a.end(), extra.begin(), extra.end());
  return a;
}

TEST(SimProbe, TcpStreamIdentifyAndRate) {
  test::SimProcess sim(fast_args());
  Link link(test::connect_tcp(sim.endpoints["probe_tcp"]));
  ASSERT_TRUE(link.ok());
  auto first = link.next_frame();
  ASSERT_TRUE(first);
  for (int k = 0; k < 30; ++k) {
    auto f = link.next_frame();
    ASSERT_TRUE(f);
    EXPECT_EQ(f->sequence, first->sequence + 1u + static_cast<std::uint32_t>(k));
    EXPECT_EQ(f->time_us, 100000ull * (f->sequence + 1ull));  // 10 Hz, stamped by the probe
    // At rest with no noise: about 1 g on the accelerometers (1e5 counts/s per g, 0.1 s).
    const double g = std::sqrt(double(f->accel[0]) * f->accel[0] + double(f->accel[1]) * f->accel[1] +
                               double(f->accel[2]) * f->accel[2]);
    EXPECT_NEAR(g, 1.0e4, 20.0);
    EXPECT_EQ(f->gyro_temperature_cdeg, 2500);
  }
  link.send(probe::encode_packet(probe::Type::Identify));
  std::optional<probe::Identity> id;
  while (auto p = link.next())
    if ((id = probe::decode_identity(*p))) break;
  ASSERT_TRUE(id);
  EXPECT_EQ(id->serial_number, "SIM-9");
  EXPECT_EQ(id->base_rate_hz, 50);
  EXPECT_EQ(id->sample_rate_hz, 10);
  auto ack = link.command(probe::encode_set_rate(7));
  ASSERT_TRUE(ack);
  EXPECT_EQ(ack->result, probe::Result::BadValue);
  ack = link.command(probe::encode_set_rate(25));
  ASSERT_TRUE(ack);
  EXPECT_EQ(ack->result, probe::Result::Ok);
  auto a = link.next_frame(), b = link.next_frame();
  ASSERT_TRUE(a && b);
  EXPECT_EQ(b->time_us - a->time_us, 40000u);
  ack = link.command(probe::encode_packet(probe::Type::CoeffRead));
  ASSERT_TRUE(ack);
  EXPECT_EQ(ack->result, probe::Result::Unsupported);
}

TEST(SimProbe, PtyStream) {
  test::SimProcess sim(fast_args());
  const std::string path = sim.endpoints["probe_tty"];
  const int fd = ::open(path.c_str(), O_RDWR | O_NOCTTY | O_CLOEXEC);
  ASSERT_GE(fd, 0) << path;
  termios tio{};
  ::tcgetattr(fd, &tio);
  ::cfmakeraw(&tio);
  ::tcsetattr(fd, TCSANOW, &tio);
  ::tcflush(fd, TCIFLUSH);
  Link link(fd);
  auto a = link.next_frame();
  ASSERT_TRUE(a);
  for (int k = 0; k < 20; ++k) {
    auto f = link.next_frame();
    ASSERT_TRUE(f);
    EXPECT_EQ(f->sequence, a->sequence + 1u + static_cast<std::uint32_t>(k));
  }
  auto ack = link.command(probe::encode_packet(probe::Type::StopStream));
  ASSERT_TRUE(ack);
  EXPECT_EQ(ack->result, probe::Result::Ok);
  EXPECT_FALSE(link.next_frame(300));
}

TEST(SimProbe, CorruptedFramesAreCountedNeverDecoded) {
  test::SimProcess sim({"--time-scale", "100", "--noise", "none", "--seed", "9"});
  Link link(test::connect_tcp(sim.endpoints["probe_tcp"]));
  ASSERT_TRUE(link.ok());
  auto ack = link.command(probe::encode_packet(probe::Type::StopStream));
  ASSERT_TRUE(ack && ack->result == probe::Result::Ok);
  ASSERT_EQ(sim.control("probe-corrupt 0.2"), "ok");
  const auto before = sim.status();
  link.decoder.reset_sequence();
  ASSERT_TRUE(link.command(probe::encode_packet(probe::Type::StartStream)));
  std::vector<probe::DataFrame> frames;
  while (frames.size() < 300) {
    auto f = link.next_frame();
    ASSERT_TRUE(f);
    frames.push_back(*f);
  }
  ack = link.command(probe::encode_packet(probe::Type::StopStream));
  ASSERT_TRUE(ack);
  while (auto f = link.next_frame(200)) frames.push_back(*f);  // none after the ack, but be sure
  const auto after = sim.status();
  const std::uint64_t sent = after["frames_sent"].get<std::uint64_t>() - before["frames_sent"].get<std::uint64_t>();
  const std::uint64_t corrupted =
      after["frames_corrupted"].get<std::uint64_t>() - before["frames_corrupted"].get<std::uint64_t>();
  EXPECT_GT(corrupted, 20u);
  EXPECT_EQ(frames.size() + corrupted, sent);
  const auto& s = link.decoder.stats();
  EXPECT_GE(s.crc_errors, corrupted);
  // Every period between the first and last decoded frame is either decoded or missing.
  EXPECT_EQ(s.frames_missing, frames.back().sequence - frames.front().sequence + 1u - frames.size());
  EXPECT_LE(s.frames_missing, corrupted);
  EXPECT_GT(s.frames_missing, 0u);
  for (std::size_t k = 0; k < frames.size(); ++k) {  // every decoded number is intact
    EXPECT_EQ(frames[k].time_us, 100000ull * (frames[k].sequence + 1ull));
    const double g = std::sqrt(double(frames[k].accel[0]) * frames[k].accel[0] +
                               double(frames[k].accel[1]) * frames[k].accel[1] +
                               double(frames[k].accel[2]) * frames[k].accel[2]);
    EXPECT_NEAR(g, 1.0e4, 20.0);
    EXPECT_EQ(frames[k].gyro_temperature_cdeg, 2500);
  }
}

TEST(SimProbe, StallLeavesAGap) {
  test::SimProcess sim(fast_args());
  Link link(test::connect_tcp(sim.endpoints["probe_tcp"]));
  ASSERT_TRUE(link.ok());
  ASSERT_TRUE(link.next_frame());
  ASSERT_EQ(sim.control("probe-stall 300"), "ok");
  const auto t0 = Clock::now();
  std::optional<probe::DataFrame> f;
  // Frames already on the way may still arrive; then nothing until the stall ends.
  std::uint64_t gaps = 0;
  while ((f = link.next_frame()) && (gaps = link.decoder.stats().sequence_gaps) == 0) {
  }
  ASSERT_TRUE(f);
  EXPECT_GE(Clock::now() - t0, std::chrono::milliseconds(250));
  EXPECT_EQ(gaps, 1u);
  // 300 ms at x50 and 10 Hz: about 150 periods missing.
  EXPECT_GT(link.decoder.stats().frames_missing, 100u);
  EXPECT_GT(sim.status()["frames_stalled"].get<int>(), 100);
}

TEST(SimProbe, DisconnectThenReconnect) {
  test::SimProcess sim(fast_args());
  Link link(test::connect_tcp(sim.endpoints["probe_tcp"]));
  ASSERT_TRUE(link.next_frame());
  ASSERT_EQ(sim.control("probe-disconnect"), "ok");
  while (link.next_frame(1000)) {
  }
  EXPECT_TRUE(link.eof());
  Link again(test::connect_tcp(sim.endpoints["probe_tcp"]));
  ASSERT_TRUE(again.ok());
  EXPECT_TRUE(again.next_frame());
}

TEST(SimProbe, FlipAndWrongFlipOnASingleAxisTable) {
  test::SimProcess sim(fast_args({"--stand-axes", "1"}));
  Link link(test::connect_tcp(sim.endpoints["probe_tcp"]));
  auto up_axis = [&](int skip) {
    for (int k = 0; k < skip; ++k) link.next_frame();
    auto f = link.next_frame();
    int best = 0;
    for (int i = 1; i < 3; ++i)
      if (std::abs(f->accel[i]) > std::abs(f->accel[best])) best = i;
    return (f->accel[best] > 0 ? 1 : -1) * (best + 1);  // +1 = +X up, -3 = -Z up, ...
  };
  EXPECT_EQ(up_axis(0), -3);  // default mount: -Z up (z down)
  EXPECT_EQ(sim.control("flip +X"), "ok mounted +X");
  EXPECT_EQ(up_axis(10), 1);
  ASSERT_EQ(sim.control("wrong-flip"), "ok");
  EXPECT_EQ(sim.control("flip +X"), "ok mounted +Y");  // the operator turned it the wrong way
  EXPECT_EQ(up_axis(10), 2);
  EXPECT_EQ(sim.control("flip sideways"), "error flip: expected an up axis such as +X or -Z");
}

}  // namespace
}  // namespace fogcal
