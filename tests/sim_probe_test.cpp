// fogcal-sim's probe stream over TCP and the pty, decoded with the shared codec; probe faults.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <poll.h>
#include <termios.h>
#include <unistd.h>

#include <sys/stat.h>
#include <zlib.h>

#include <chrono>
#include <cmath>
#include <thread>

#include "fogcal/wire/coefficient_image.hpp"
#include "fogcal/wire/probe_protocol.hpp"
#include "sim_process.hpp"

namespace fogcal {
namespace {

namespace probe = wire::probe;
using Clock = std::chrono::steady_clock;

using test::Link;

std::vector<std::string> fast_args(std::vector<std::string> extra = {}) {
  return test::fast_sim_args(50, 9, std::move(extra));
}

/// The simulator's pty (or the stable link to it) opened in raw mode, as a serial port is; -1 if
/// it cannot be opened.
int open_raw_tty(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDWR | O_NOCTTY | O_CLOEXEC);
  if (fd < 0) return fd;
  termios tio{};
  ::tcgetattr(fd, &tio);
  ::cfmakeraw(&tio);
  ::tcsetattr(fd, TCSANOW, &tio);
  return fd;
}

/// The next `n` data frames, each checked to follow the one before in sequence (none lost); fewer
/// (and a failure) if one does not come.
std::vector<probe::DataFrame> consecutive_frames(Link& link, int n) {
  std::vector<probe::DataFrame> frames;
  for (int k = 0; k < n; ++k) {
    const auto f = link.next_frame();
    if (!f) {
      ADD_FAILURE() << "frame " << k << " of " << n << " did not come";
      break;
    }
    if (!frames.empty()) {
      EXPECT_EQ(f->sequence, frames.back().sequence + 1u) << "frame " << k;
    }
    frames.push_back(*f);
  }
  return frames;
}

TEST(SimProbe, TcpStreamIdentifyAndRate) {
  test::SimProcess sim(fast_args());
  Link link(test::connect_tcp(sim.endpoints["probe_tcp"]));
  ASSERT_TRUE(link.ok());
  const std::vector<probe::DataFrame> frames = consecutive_frames(link, 31);
  ASSERT_EQ(frames.size(), 31u);
  for (const probe::DataFrame& f : frames) {
    EXPECT_EQ(f.time_us, 100000ull * (f.sequence + 1ull));  // 10 Hz, stamped by the probe
    // At rest with no noise: about 1 g on the accelerometers (1e5 counts/s per g, 0.1 s).
    const double g = std::sqrt(double(f.accel[0]) * f.accel[0] + double(f.accel[1]) * f.accel[1] +
                               double(f.accel[2]) * f.accel[2]);
    EXPECT_NEAR(g, 1.0e4, 20.0);
    EXPECT_EQ(f.gyro_temperature_cdeg, 2500);
  }
  ASSERT_TRUE(link.send(probe::encode_packet(probe::Type::Identify)));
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
  ack = link.command(probe::encode_packet(std::uint8_t{0x3F}, {}));  // no such command
  ASSERT_TRUE(ack);
  EXPECT_EQ(ack->command, 0x3F);
  EXPECT_EQ(ack->result, probe::Result::Unsupported);
}

TEST(SimProbe, PtyStream) {
  test::SimProcess sim(fast_args());
  const std::string path = sim.endpoints["probe_tty"];
  const int fd = open_raw_tty(path);
  ASSERT_GE(fd, 0) << path;
  ::tcflush(fd, TCIFLUSH);
  Link link(fd);
  ASSERT_EQ(consecutive_frames(link, 21).size(), 21u);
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
  std::vector<probe::DataFrame> frames;
  ASSERT_TRUE(link.command(probe::encode_packet(probe::Type::StartStream), &frames));
  while (frames.size() < 300) {
    auto f = link.next_frame();
    ASSERT_TRUE(f);
    frames.push_back(*f);
  }
  // The frames sent before the stop's Ack count too (at ×100 a few arrive while it is awaited;
  // dropping them failed the count below now and then).
  ack = link.command(probe::encode_packet(probe::Type::StopStream), &frames);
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
  // The axis up in the first frame made wholly after the simulator's time `after` (its status
  // "time", read right after a flip): frames made before, however many are queued, do not count.
  auto up_axis = [&](double after) {
    std::optional<probe::DataFrame> f;
    do f = link.next_frame();
    while (f && static_cast<double>(f->time_us) * 1e-6 - 0.1 < after);
    if (!f) return 0;
    int best = 0;
    for (int i = 1; i < 3; ++i)
      if (std::abs(f->accel[i]) > std::abs(f->accel[best])) best = i;
    return (f->accel[best] > 0 ? 1 : -1) * (best + 1);  // +1 = +X up, -3 = -Z up, ...
  };
  auto now = [&] { return sim.status()["time"].get<double>(); };
  EXPECT_EQ(up_axis(0.0), -3);  // default mount: -Z up (z down)
  EXPECT_EQ(sim.control("flip +X"), "ok mounted +X");
  EXPECT_EQ(up_axis(now()), 1);
  ASSERT_EQ(sim.control("wrong-flip"), "ok");
  EXPECT_EQ(sim.control("flip +X"), "ok mounted +Y");  // the operator turned it the wrong way
  EXPECT_EQ(up_axis(now()), 2);
  EXPECT_EQ(sim.control("flip sideways"), "error flip: expected an up axis such as +X or -Z");
}

// The pty line hung up (a USB-serial adapter unplugged): the reader holding it open sees the
// hang-up; the stable link vanishes while unplugged and comes back on a new pty; the TCP stream
// and the probe's sequence carry on.
TEST(SimProbe, PtyHangupIsSeenAndTheLinkComesBackOnANewPty) {
  test::SimProcess sim(fast_args());
  const std::string link_path = sim.endpoints["probe_tty_link"];
  const std::string old_path = sim.endpoints["probe_tty"];
  const int fd = open_raw_tty(link_path);
  ASSERT_GE(fd, 0) << link_path;
  Link pty(fd);
  Link tcp(test::connect_tcp(sim.endpoints["probe_tcp"]));
  ASSERT_TRUE(tcp.ok());
  const auto before = pty.next_frame();
  ASSERT_TRUE(before);
  ASSERT_TRUE(tcp.next_frame());
  tcp.decoder.reset_sequence();
  EXPECT_EQ(sim.control("probe-hangup -5"), "error probe-hangup: expected a replug time in ms");
  EXPECT_EQ(sim.control("probe-hangup soon"), "error probe-hangup: expected a replug time in ms");
  ASSERT_EQ(sim.control("probe-hangup 1500"), "ok");  // long enough to look while unplugged, under load too
  // The reader sees the hang-up: POLLHUP, then end of file (or EIO), within a second.
  const auto t0 = Clock::now();
  bool hung_up = false;
  while (!hung_up && Clock::now() - t0 < std::chrono::seconds(1)) {
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, 100) > 0 && (p.revents & POLLHUP)) {
      std::uint8_t buf[4096];
      ssize_t n;
      while ((n = ::read(fd, buf, sizeof buf)) > 0) {  // frames already on the line first
      }
      hung_up = n == 0 || errno == EIO;
    }
  }
  ASSERT_TRUE(hung_up);
  const std::uint8_t byte = 0;
  EXPECT_EQ(::write(fd, &byte, 1), -1);
  EXPECT_EQ(errno, EIO);
  // Unplugged: no link, no pty path in the status.
  struct stat st_link{};
  EXPECT_NE(::lstat(link_path.c_str(), &st_link), 0);
  EXPECT_EQ(sim.status()["probe_tty"], "");
  // The TCP stream was not touched: no gap while the line was unplugged.
  for (int k = 0; k < 50; ++k) ASSERT_TRUE(tcp.next_frame());
  EXPECT_EQ(tcp.decoder.stats().sequence_gaps, 0u);
  // Replugged: a new pty (the old one is still held open here), the link points at it.
  const auto deadline = Clock::now() + std::chrono::seconds(6);
  while (::lstat(link_path.c_str(), &st_link) != 0 && Clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  EXPECT_GE(Clock::now() - t0, std::chrono::milliseconds(1450));
  const auto status = sim.status();
  EXPECT_EQ(status["probe_tty_replugs"], 1);
  const std::string new_path = status["probe_tty"];
  EXPECT_NE(new_path, old_path);
  char target[256] = {};
  ASSERT_GT(::readlink(link_path.c_str(), target, sizeof target - 1), 0);
  EXPECT_EQ(std::string(target), new_path);
  const int fd2 = open_raw_tty(link_path);
  ASSERT_GE(fd2, 0);
  Link again(fd2);
  const auto after = again.next_frame();
  ASSERT_TRUE(after);
  // The probe kept running: 1.5 s at x50 and 10 Hz is about 750 periods.
  EXPECT_GT(after->sequence, before->sequence + 150u);
  auto ack = again.command(probe::encode_packet(probe::Type::StopStream));
  ASSERT_TRUE(ack);
  EXPECT_EQ(ack->result, probe::Result::Ok);
}

std::optional<probe::CoeffData> coeff_read(Link& link, std::uint32_t offset, std::uint8_t count,
                                           std::optional<probe::Ack>* refused = nullptr) {
  if (!link.send(probe::encode_coeff_read(offset, count))) return std::nullopt;
  // Data frames keep coming while streaming: give the reply 5 s, not forever.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  while (std::chrono::steady_clock::now() < deadline) {
    auto p = link.next();
    if (!p) break;
    if (auto d = probe::decode_coeff_data(*p)) return d;
    if (auto a = probe::decode_ack(*p); a && a->command == static_cast<std::uint8_t>(probe::Type::CoeffRead)) {
      if (refused) *refused = a;
      return std::nullopt;
    }
  }
  return std::nullopt;
}

std::vector<std::uint8_t> read_file(Link& link, std::uint8_t chunk) {
  std::vector<std::uint8_t> file;
  for (;;) {
    auto d = coeff_read(link, static_cast<std::uint32_t>(file.size()), chunk);
    if (!d) {
      ADD_FAILURE() << "CoeffRead at " << file.size() << " got no CoeffData";
      return file;
    }
    EXPECT_EQ(d->offset, file.size());
    file.insert(file.end(), d->bytes.begin(), d->bytes.end());
    if (d->bytes.size() < chunk) return file;
  }
}

probe::Result write_file(Link& link, const std::vector<std::uint8_t>& file, std::size_t chunk) {
  // Back to front, so the offsets matter.
  std::vector<std::size_t> starts;
  for (std::size_t at = 0; at < file.size(); at += chunk) starts.push_back(at);
  for (auto it = starts.rbegin(); it != starts.rend(); ++it) {
    const std::size_t n = std::min(chunk, file.size() - *it);
    auto ack = link.command(probe::encode_coeff_write(static_cast<std::uint32_t>(*it),
                                                      std::span(file.data() + *it, n)));
    if (!ack) return probe::Result::Busy;
    if (ack->result != probe::Result::Ok) return ack->result;
  }
  return probe::Result::Ok;
}

std::uint32_t zlib_crc(const std::vector<std::uint8_t>& bytes) {
  return static_cast<std::uint32_t>(::crc32(::crc32(0L, Z_NULL, 0), bytes.data(), static_cast<uInt>(bytes.size())));
}

// A valid coefficient image for this probe (docs/coefficient-file.md): the probe only keeps those.
std::vector<std::uint8_t> image_for(const std::string& serial, double bias) {
  wire::coeff::Image img;
  img.probe_serial = serial;
  img.run_id = 1;
  img.created_unix_s = 1714564800;
  img.correction.accel_bias = {bias, -bias, 2 * bias};
  img.correction.accel_matrix = {1e-4, 0, 0, 0, 1e-4, 0, 0, 0, 1e-4};
  img.correction.gyro_scale = {2062648.0, 2062648.0, 2062648.0};
  img.correction.gyro_axis_matrix = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  return wire::coeff::encode(img);
}

bool coefficients_invalid(Link& link) {
  const auto f = link.next_frame();
  return f && (f->status & probe::data_status::kCoefficientsInvalid);
}

TEST(SimProbe, CoefficientFileRoundTripAndBadCrc) {
  test::SimProcess sim(fast_args());
  Link link(test::connect_tcp(sim.endpoints["probe_tcp"]));
  ASSERT_TRUE(link.ok());
  const std::vector<std::uint8_t> file = image_for("SIM-9", 12.5), other = image_for("SIM-9", -3.25);
  ASSERT_EQ(file.size(), 424u);
  // No file yet: a read at 0 is empty, and every frame says the coefficients are invalid.
  auto empty = coeff_read(link, 0, 100);
  ASSERT_TRUE(empty);
  EXPECT_TRUE(empty->bytes.empty());
  for (int k = 0; k < 5; ++k) EXPECT_TRUE(coefficients_invalid(link));
  // Round trip, while streaming.
  ASSERT_EQ(write_file(link, file, probe::kCoeffChunkMax), probe::Result::Ok);
  auto ack = link.command(probe::encode_coeff_commit(static_cast<std::uint32_t>(file.size()), zlib_crc(file)));
  ASSERT_TRUE(ack);
  ASSERT_EQ(ack->result, probe::Result::Ok);
  EXPECT_EQ(read_file(link, 200), file);
  EXPECT_EQ(read_file(link, 106), file);  // 424 = 4 x 106: the last read is empty
  EXPECT_EQ(sim.status()["coeff_file_bytes"], 424);
  EXPECT_EQ(sim.status()["coeff_valid"], true);
  EXPECT_FALSE(coefficients_invalid(link));
  // Kept across stream stop and start, and the same file on the pty: one probe.
  ASSERT_EQ(link.command(probe::encode_packet(probe::Type::StopStream))->result, probe::Result::Ok);
  ASSERT_EQ(link.command(probe::encode_packet(probe::Type::StartStream))->result, probe::Result::Ok);
  EXPECT_EQ(read_file(link, 251), file);
  {
    const int fd = open_raw_tty(sim.endpoints["probe_tty"]);
    ASSERT_GE(fd, 0);
    Link pty(fd);
    EXPECT_EQ(read_file(pty, 250), file);
  }
  // A bad CRC: refused, the stored file unchanged.
  ASSERT_EQ(write_file(link, other, 64), probe::Result::Ok);
  ack = link.command(probe::encode_coeff_commit(static_cast<std::uint32_t>(other.size()), zlib_crc(other) ^ 1u));
  ASSERT_TRUE(ack);
  EXPECT_EQ(ack->result, probe::Result::BadCrc);
  EXPECT_EQ(read_file(link, 200), file);
  // The staging buffer survives a failed commit: the right CRC then commits it.
  ack = link.command(probe::encode_coeff_commit(static_cast<std::uint32_t>(other.size()), zlib_crc(other)));
  ASSERT_TRUE(ack);
  EXPECT_EQ(ack->result, probe::Result::Ok);
  EXPECT_EQ(read_file(link, 200), other);
  // Bad requests.
  std::optional<probe::Ack> refused;
  EXPECT_FALSE(coeff_read(link, 425, 10, &refused));
  ASSERT_TRUE(refused);
  EXPECT_EQ(refused->result, probe::Result::BadValue);  // past the end of the file
  const std::uint8_t chunk[8] = {};
  ack = link.command(probe::encode_coeff_write(probe::kCoeffFileMax - 4, chunk));
  ASSERT_TRUE(ack);
  EXPECT_EQ(ack->result, probe::Result::BadValue);  // beyond the capacity
  const std::uint8_t short_commit[7] = {};
  ack = link.command(probe::encode_packet(probe::Type::CoeffCommit, short_commit));
  ASSERT_TRUE(ack);
  EXPECT_EQ(ack->result, probe::Result::BadLength);
  ack = link.command(probe::encode_coeff_commit(probe::kCoeffFileMax + 1, 0));
  ASSERT_TRUE(ack);
  EXPECT_EQ(ack->result, probe::Result::BadValue);
  EXPECT_EQ(read_file(link, 200), other);
}

}  // namespace
}  // namespace fogcal
