// bench::ProbeClock against links whose truth is known: frames made at known host times, read
// after a latency (jitter, bursts, a backlog while the reader was stopped, a lagging simulator).
// What the sequencer relies on (docs/sequencer.md §Time): the probe time it gives for a host
// moment H is never earlier than the last frame made by H, less the link's least latency (so a
// frame made before a stand reply is never taken for one made after it), and not much later
// either (so steps do not wait for nothing).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <random>
#include <vector>

#include "fogcal/bench/probe_clock.hpp"

namespace {

using fogcal::bench::ProbeClock;

struct Frame {
  double probe = 0.0;     // probe time at the end of its period, s
  double made = 0.0;      // host time it was made (sent), s
  double received = 0.0;  // host time it was read, s
};

struct Link {
  double period = 0.1;           // probe s per frame
  double host_per_probe = 1.0;   // the clocks' rate (1/time-scale for a simulator)
  double least_latency = 0.004;  // host s: a frame's transmission time on a serial line
  double jitter = 0.001;         // host s, mean of an exponential on top
  std::size_t burst = 1;         // frames delivered together (a USB adapter's buffer)
  double stop_at = -1.0, stop_for = 0.0;  // the reader stopped (SIGSTOP) over this host span
  double lag_every = 0.0, lag_for = 0.0;  // the maker falls behind this often (host s) for this long
  double start_probe = 1234.5;   // the probe's clock at the first frame
};

std::vector<Frame> make_frames(const Link& l, std::size_t n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::exponential_distribution<double> jitter(1.0 / l.jitter);
  std::vector<Frame> frames(n);
  double lag_until = -1.0;
  for (std::size_t i = 0; i < n; ++i) {
    Frame& f = frames[i];
    f.probe = l.start_probe + static_cast<double>(i) * l.period;
    double made = 100.0 + static_cast<double>(i) * l.period * l.host_per_probe;
    // A lagging maker (the simulator's world loop on a loaded machine): frames due in the lag are
    // made together at its end, and the world's time stands still meanwhile.
    if (l.lag_every > 0.0) {
      if (made > lag_until && std::fmod(made, l.lag_every) < l.period * l.host_per_probe) lag_until = made + l.lag_for;
      if (made < lag_until) made = lag_until;
    }
    f.made = made;
    f.received = made + l.least_latency + jitter(rng);
  }
  // Bursts: every frame of a group is read when the group's last frame arrives.
  for (std::size_t i = 0; i < n; i += l.burst) {
    const std::size_t last = std::min(n, i + l.burst) - 1;
    for (std::size_t j = i; j <= last; ++j) frames[j].received = std::max(frames[j].received, frames[last].received);
  }
  // In order, and a stopped reader reads the backlog on resume.
  for (std::size_t i = 0; i < n; ++i) {
    if (l.stop_at >= 0.0 && frames[i].received >= l.stop_at && frames[i].received < l.stop_at + l.stop_for)
      frames[i].received = l.stop_at + l.stop_for + 1e-6 * static_cast<double>(i);
    if (i > 0) frames[i].received = std::max(frames[i].received, frames[i - 1].received + 1e-7);
  }
  return frames;
}

/// The last frame made by host time `h` (the truth of "where the probe's clock stands").
double last_made_by(const std::vector<Frame>& frames, double h) {
  double t = -1e300;
  for (const Frame& f : frames)
    if (f.made <= h) t = std::max(t, f.probe);
  return t;
}

/// Feeds the frames in order; at random host moments between reads, compares the clock's probe
/// time with the truth. Returns the largest lateness (s of probe time) seen.
double check(const Link& l, std::size_t n, std::uint64_t seed) {
  const std::vector<Frame> frames = make_frames(l, n, seed);
  std::mt19937_64 rng(seed + 1);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  ProbeClock clock;
  double worst_late = 0.0;
  std::size_t queries = 0;
  for (std::size_t i = 0; i < n; ++i) {
    clock.add(frames[i].probe, frames[i].received);
    if (i < 20) continue;  // a few frames to learn the rate from
    // A stand reply at a random moment since the frame before (the host may query only once a
    // frame received after the moment is in, as the sequencer does).
    const double h = frames[i - 1].received + u(rng) * (frames[i].received - frames[i - 1].received);
    if (!clock.covers(h)) {
      ADD_FAILURE() << "frame " << i << ": a frame received after " << h << " is in, yet the clock does not cover it";
      continue;
    }
    const auto p = clock.probe_time_at(h);
    if (!p) continue;  // possible only while the frames so far show no rising line
    ++queries;
    const double truth = last_made_by(frames, h);
    // Never earlier than the last frame made by then, less the least latency and the least jitter
    // of the frames so far (the minimum of hundreds of exponentials: below their mean), in probe
    // time; the sequencer's one-period guard covers both.
    EXPECT_GE(*p, truth - (l.least_latency + l.jitter) / l.host_per_probe) << std::setprecision(12) << "frame " << i << " host " << h << " p " << *p << " truth " << truth;
    worst_late = std::max(worst_late, *p - truth);
  }
  EXPECT_GT(queries, n / 2);
  return worst_late;
}

TEST(ProbeClock, SerialLinkWithJitterAndACrystalsSkew) {
  Link l;
  l.host_per_probe = 1.0 + 47e-6;
  // Later than the truth by at most one period (the truth is the last whole frame) and a few
  // jitter means (the line is the lower hull, a few ms below typical frames).
  EXPECT_LE(check(l, 3000, 1), l.period + 10.0 * l.jitter);
}

TEST(ProbeClock, TimeScaledSimulatorOnLoopback) {
  Link l;
  l.host_per_probe = 1.0 / 50.0;
  l.least_latency = 50e-6;
  l.jitter = 100e-6;
  EXPECT_LE(check(l, 5000, 2), l.period + 10.0 * l.jitter / l.host_per_probe);
}

TEST(ProbeClock, AReaderStoppedForAWhileReadsItsBacklogWithoutBeingFooled) {
  // SIGSTOP for 0.4 s at ×50: 20 s of probe time, 200 frames (far more than the clock's last 64
  // frames; within its 0.5 s of host time), read in one burst on resume, 3 s of host time (1500
  // frames) into the 4000 frames' 8 s.
  Link l;
  l.host_per_probe = 1.0 / 50.0;
  l.least_latency = 50e-6;
  l.jitter = 100e-6;
  l.stop_at = 100.0 + 3.0;
  l.stop_for = 0.4;
  EXPECT_LE(check(l, 4000, 3), l.period + 10.0 * l.jitter / l.host_per_probe);
}

TEST(ProbeClock, BurstyUsbAdapter) {
  Link l;
  l.burst = 5;
  l.least_latency = 0.002;
  EXPECT_LE(check(l, 3000, 4), l.period * static_cast<double>(l.burst) + 10.0 * l.jitter);
}

TEST(ProbeClock, LaggingSimulatorMakesFramesInCatchUpBursts) {
  Link l;
  l.host_per_probe = 1.0 / 50.0;
  l.least_latency = 50e-6;
  l.jitter = 100e-6;
  l.lag_every = 1.0;
  l.lag_for = 0.05;  // 2.5 s of probe time made late, once a second
  const double late = check(l, 5000, 5);
  EXPECT_LE(late, l.lag_for / l.host_per_probe + l.period + 10.0 * l.jitter / l.host_per_probe);
}

TEST(ProbeClock, NeedsAFrameAfterTheMomentAndIgnoresTimeGoingBack) {
  ProbeClock c;
  EXPECT_FALSE(c.covers(0.0));
  c.add(10.0, 100.0);
  EXPECT_FALSE(c.covers(99.0));  // one frame says nothing of the rate
  c.add(10.1, 100.1);
  EXPECT_TRUE(c.covers(100.05));
  EXPECT_FALSE(c.covers(100.1));  // not after the last frame: would be extrapolated
  EXPECT_NEAR(*c.probe_time_at(100.05), 10.05, 1e-12);
  c.add(9.0, 100.2);  // back in time: ignored
  EXPECT_EQ(c.frames(), 2u);
  c.add(10.2, 100.2);
  EXPECT_NEAR(*c.rate(), 1.0, 1e-12);
  c.reset();
  EXPECT_EQ(c.frames(), 0u);
  EXPECT_FALSE(c.rate());
}

TEST(ProbeClock, FramesReadTogetherAtTheStartDoNotStopTheClock) {
  // The frames kept while a command waited for its reply are read at once: a flat start.
  ProbeClock c;
  for (int i = 0; i < 5; ++i) c.add(0.1 * i, 5.0);
  for (int i = 5; i < 50; ++i) c.add(0.1 * i, 5.0 + 0.1 * (i - 4));
  ASSERT_TRUE(c.rate());
  EXPECT_NEAR(*c.rate(), 1.0, 1e-9);
  EXPECT_NEAR(*c.probe_time_at(7.0), 2.4, 1e-9);
}

}  // namespace
