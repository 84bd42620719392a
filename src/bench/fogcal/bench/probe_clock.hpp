#pragma once
// Where the probe's clock stands at a moment of the host's clock, from the frames received so far
// (docs/sequencer.md §Time). The probe stamps every frame with its own time; the host stamps it
// with the time it received it. A frame is never received before it was made, so every point
// (probe time, receive time) lies on or above the line "made at", shifted by the link's least
// latency; frames that waited (in a socket while fogcal was stopped, in a USB adapter's buffer,
// behind a slow stand poll) lie above it.
//
// The rate of the probe's clock against the host's (≈ 1 on a bench, 1/time-scale for a
// time-scaled simulator) is the slope of the lower convex hull's supporting line at the mean
// probe time: the linear programme of Moon, Skelly & Towsley (1999, "Estimation and removal of
// clock skew from network delay measurements"), over every frame since the link was opened, so a
// backlog or a burst does not bend it. The line's offset puts it below the recent frames: those
// received in the last kRecentHost seconds of the host's clock and at least the last
// kRecentFrames, so a backlog read at once after the reader was starved (shorter than that) still
// has frames received on time below it, and a slowly changing rate is followed. A stand event the
// host saw at time H is placed on the probe's clock where that line reaches H: no frame made
// before the event is ever dated after it, except by the link's least latency (a frame's
// transmission time on a serial line) and its least jitter among the recent frames; an error in
// the rate only makes the estimate later (the line touches the recent frames from below), never
// earlier.

#include <cstddef>
#include <deque>
#include <optional>
#include <vector>

namespace fogcal::bench {

class ProbeClock {
 public:
  /// A frame: its probe time (s) and the host time it was received (s). Frames come in order;
  /// one whose probe time is not after the last one's is ignored (the frame checks report it).
  void add(double probe_s, double received_s);
  /// Forgets every frame (after the link was reopened: the probe may have restarted).
  void reset();

  /// True once a frame received after `host_s` has been added: then the probe time at `host_s`
  /// is interpolated between frames, not extrapolated.
  bool covers(double host_s) const { return count_ >= 2 && last_received_ > host_s; }
  /// The probe time at host time `host_s` (needs covers(host_s); nullopt otherwise).
  std::optional<double> probe_time_at(double host_s) const;
  /// Host seconds per probe second of the current estimate (nullopt with fewer than 2 frames).
  std::optional<double> rate() const;
  std::size_t frames() const { return count_; }

 private:
  struct Point {
    double x;  // probe time, s, relative to the first frame
    double y;  // receive time, s, relative to the first frame
  };
  /// The rate: the slope of the lower hull's supporting line at the mean probe time.
  std::optional<double> slope() const;

  static constexpr std::size_t kRecentFrames = 64;
  static constexpr double kRecentHost = 0.5;  // s of host time

  std::vector<Point> hull_;  // lower convex hull, x increasing
  std::deque<Point> recent_;  // the frames received in the last kRecentHost s, at least kRecentFrames
  double x0_ = 0.0, y0_ = 0.0;
  double sum_x_ = 0.0;
  std::size_t count_ = 0;
  double last_x_ = 0.0, last_received_ = 0.0;
};

}  // namespace fogcal::bench
