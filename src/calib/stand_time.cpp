#include "fogcal/calib/stand_time.hpp"

#include <algorithm>
#include <cmath>
#include <optional>
#include <stdexcept>
#include <variant>

#include "fogcal/model/stand.hpp"

namespace fogcal::calib {

double profile_duration(double distance, double rate, double accel) {
  const double d = std::abs(distance);
  if (d < rate * rate / accel) return 2.0 * std::sqrt(d / accel);
  return 2.0 * rate / accel + (d - rate * rate / accel) / rate;
}

namespace {

constexpr double kAtTarget = 1e-3;  // rad: an axis this close to its target is not moved (sequencer)

class Stepper {
 public:
  Stepper(const StandTimeModel& m) : m_(m), dt_(m.sample_period) {
    if (!(m.sample_period > 0.0)) throw std::invalid_argument("stand time: the sample period must be positive");
    for (int a = 0; a < m.axes; ++a)
      if (!(m.axis[static_cast<std::size_t>(a)].rate > 0.0) || !(m.axis[static_cast<std::size_t>(a)].accel > 0.0))
        throw std::invalid_argument("stand time: every axis needs a positive profile rate and acceleration");
  }

  void step(const PlanStep& s) {
    if (const auto* st = std::get_if<StaticStep>(&s)) return dwell(st->up, st->heading, st->settle, st->dwell_frames);
    if (const auto* re = std::get_if<RecordStep>(&s)) return dwell(re->up, re->heading, re->settle, re->frames);
    if (const auto* sn = std::get_if<StationStep>(&s)) return station(*sn);
    turn(std::get<TurnStep>(s));
  }

  const StandTime& time() const { return t_; }

 private:
  /// Moves the axes to their targets together; true if any moved.
  bool move(std::optional<double> inclination, std::optional<double> toolface, std::optional<double> azimuth) {
    double longest = 0.0;
    bool moved = false;
    auto go = [&](int axis, std::optional<double> target) {
      if (!target) return;
      double& here = at_[static_cast<std::size_t>(axis)];
      if (std::abs(here - *target) <= kAtTarget) return;
      const AxisProfile& p = m_.axis[static_cast<std::size_t>(axis)];
      longest = std::max(longest, profile_duration(*target - here, p.rate, p.accel));
      here = *target;
      moved = true;
    };
    go(1, inclination);
    go(2, toolface);
    go(0, azimuth);
    if (moved) t_.moves += longest + m_.in_position_settle + m_.reply_latency;
    return moved;
  }

  /// The pose of a static point or record (docs/sequencer.md §States: Moving, AwaitingOperator),
  /// then the orientation check when `up` changed; returns the time (from the pose's moment)
  /// the check's last frame ends, 0 without a check.
  double pose(model::UpAxis up, std::optional<double> heading) {
    std::optional<double> inclination, toolface;
    if (m_.axes == 3) {
      const model::StandPose p = model::stand_pose_for(up);
      inclination = p.inclination;
      toolface = model::nearest_toolface(at_[2], p.toolface);
    }
    move(inclination, toolface, heading);
    if (known_ && known_up_ == up) return 0.0;
    known_ = true;
    known_up_ = up;
    double rest = 0.0;
    if (m_.axes == 1) {
      t_.flips += m_.flip;
      ++t_.flip_count;
      rest = m_.flip_rest;
    }
    return check_end(rest);
  }

  /// The orientation check's frames end this long after the pose's moment (frames wholly after
  /// one period beyond it and `rest`; half a period on average to the next frame's start).
  double check_end(double rest) const { return 1.5 * dt_ + rest + static_cast<double>(m_.check_frames) * dt_; }

  /// The settle (and the check), then `frames` frames.
  void settle_then(double settle, double check, double frames_s, double& bucket) {
    const double start = 1.5 * dt_ + settle;  // first frame made wholly after the settle, on average
    t_.settles += start;
    if (check > start) t_.checks += check - start;
    bucket += frames_s;
  }

  void dwell(model::UpAxis up, double heading, double settle, std::size_t frames) {
    const double check = pose(up, heading);
    settle_then(settle, check, static_cast<double>(frames) * dt_, t_.dwells);
  }

  void station(const StationStep& st) {
    move(st.inclination, model::nearest_toolface(at_[2], st.toolface), st.azimuth);
    known_ = true;
    known_up_ = st.up;
    settle_then(st.settle, check_end(0.0), static_cast<double>(st.dwell_frames) * dt_, t_.dwells);
  }

  void turn(const TurnStep& tu) {
    const double check = pose(tu.up, std::nullopt);
    const double motion = profile_duration(tu.angle, tu.rate, tu.accel);
    const double margins = 2.0 * static_cast<double>(tu.margin_frames);
    // The window (docs/sequencer.md §States: Turning): at least the profile's frames, the margins,
    // one frame and the slack; longer if the stand's "done" comes later than that allows.
    const double planned = std::ceil(motion / dt_) + margins + 1.0 + std::ceil(m_.turn_slack / dt_);
    const double needed = margins + std::ceil((motion + m_.in_position_settle + m_.reply_latency) / dt_ + 1.0);
    settle_then(tu.settle, check, std::max(planned, needed) * dt_, t_.turns);
    at_[0] += tu.angle;
  }

  const StandTimeModel& m_;
  double dt_;
  std::array<double, 3> at_{};  // homed: every axis at 0
  bool known_ = false;  // the orientation is known (checked) after the first pose
  model::UpAxis known_up_ = model::UpAxis::PlusZ;
  StandTime t_;
};

}  // namespace

StandTime predict_stand_time(const Plan& plan, const StandTimeModel& model) {
  Stepper s(model);
  for (const PlanStep& step : plan.steps) s.step(step);
  return s.time();
}

}  // namespace fogcal::calib
