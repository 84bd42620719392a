#include "fogcal/bench/probe_clock.hpp"

#include <algorithm>
#include <limits>

namespace fogcal::bench {

void ProbeClock::add(double probe_s, double received_s) {
  if (count_ == 0) {
    x0_ = probe_s;
    y0_ = received_s;
  } else if (!(probe_s > last_x_)) {
    return;
  }
  const Point p{probe_s - x0_, received_s - y0_};
  // Andrew's monotone chain, lower half: drop the last vertex while it is not strictly below the
  // segment from the one before it to the new point.
  while (hull_.size() >= 2) {
    const Point& o = hull_[hull_.size() - 2];
    const Point& a = hull_.back();
    const double cross = (a.x - o.x) * (p.y - o.y) - (a.y - o.y) * (p.x - o.x);
    if (cross > 0.0) break;
    hull_.pop_back();
  }
  hull_.push_back(p);
  recent_.push_back(p);
  while (recent_.size() > kRecentFrames && p.y - recent_.front().y > kRecentHost) recent_.pop_front();
  sum_x_ += p.x;
  ++count_;
  last_x_ = probe_s;
  if (received_s > last_received_ || count_ == 1) last_received_ = received_s;
}

void ProbeClock::reset() { *this = ProbeClock{}; }

std::optional<double> ProbeClock::slope() const {
  if (count_ < 2 || hull_.size() < 2) return std::nullopt;
  const double mean = sum_x_ / static_cast<double>(count_);
  // The edge whose span holds the mean. One that does not rise as the frames do overall holds
  // frames received together (a burst, or a backlog read at once) or made together that outweigh
  // the rest so far: no rate can be told from them until more frames have come.
  std::size_t i = 0;
  while (i + 2 < hull_.size() && hull_[i + 1].x < mean) ++i;
  const double s = (hull_[i + 1].y - hull_[i].y) / (hull_[i + 1].x - hull_[i].x);
  // The rate is also the slope from the first frame to the last, up to their latencies: a hull
  // slope far from it comes from frames made together (a lagging maker) and received apart by
  // jitter alone. Rather no estimate than that one.
  const double chord = (last_received_ - y0_) / (last_x_ - x0_);
  if (!(s > 0.5 * chord && s < 2.0 * chord)) return std::nullopt;
  return s;
}

std::optional<double> ProbeClock::probe_time_at(double host_s) const {
  if (!covers(host_s)) return std::nullopt;
  const std::optional<double> s = slope();
  if (!s) return std::nullopt;
  // The line of that slope below the recent frames: those received in the last kRecentHost
  // seconds, and at least the last kRecentFrames. Not below every frame since the start: the
  // rate is known only to a fraction of itself and a time-scaled simulator's is not constant, so
  // over a long lever arm the line falls far below the recent frames and dates host moments
  // seconds late (the sequencer then waited past the stand's watchdog). Not the last 64 frames
  // only: a backlog longer than that (frames read together after the reader was starved) lifts
  // them all, and the line on them dated host moments up to 34 s of probe time early.
  double offset = std::numeric_limits<double>::infinity();
  for (const Point& v : recent_) offset = std::min(offset, v.y - *s * v.x);
  return x0_ + (host_s - y0_ - offset) / *s;
}

std::optional<double> ProbeClock::rate() const { return slope(); }

}  // namespace fogcal::bench
