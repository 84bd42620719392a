#include "fogcal/bench/probe_clock.hpp"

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
  sum_x_ += p.x;
  ++count_;
  last_x_ = probe_s;
  if (received_s > last_received_ || count_ == 1) last_received_ = received_s;
}

void ProbeClock::reset() { *this = ProbeClock{}; }

bool ProbeClock::line(double& slope, double& offset) const {
  if (count_ < 2 || hull_.size() < 2) return false;
  const double mean = sum_x_ / static_cast<double>(count_);
  // The edge whose span holds the mean; the hull's slopes increase to the right, so if that edge
  // is not rising (a burst of frames received together at the start) the first rising edge after
  // it is the best line below every point that a clock can follow.
  std::size_t i = 0;
  while (i + 2 < hull_.size() && hull_[i + 1].x < mean) ++i;
  for (; i + 1 < hull_.size(); ++i) {
    const Point& a = hull_[i];
    const Point& b = hull_[i + 1];
    const double s = (b.y - a.y) / (b.x - a.x);
    if (s > 0.0) {
      slope = s;
      offset = a.y - s * a.x;
      return true;
    }
  }
  return false;
}

std::optional<double> ProbeClock::probe_time_at(double host_s) const {
  if (!covers(host_s)) return std::nullopt;
  double slope = 0.0, offset = 0.0;
  if (!line(slope, offset)) return std::nullopt;
  return x0_ + (host_s - y0_ - offset) / slope;
}

std::optional<double> ProbeClock::rate() const {
  double slope = 0.0, offset = 0.0;
  if (!line(slope, offset)) return std::nullopt;
  return slope;
}

}  // namespace fogcal::bench
