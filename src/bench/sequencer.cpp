#include "fogcal/bench/sequencer.hpp"

#include <algorithm>
#include <cmath>
#include <future>
#include <map>
#include <numbers>
#include <sstream>
#include <vector>

#include "fogcal/calib/observations.hpp"
#include "fogcal/model/stand.hpp"

namespace fogcal::bench {

const char* to_string(RunState s) {
  switch (s) {
    case RunState::Idle: return "Idle";
    case RunState::Connecting: return "Connecting";
    case RunState::Homing: return "Homing";
    case RunState::Moving: return "Moving";
    case RunState::Settling: return "Settling";
    case RunState::Acquiring: return "Acquiring";
    case RunState::Turning: return "Turning";
    case RunState::AwaitingOperator: return "AwaitingOperator";
    case RunState::Held: return "Held";
    case RunState::Faulted: return "Faulted";
    case RunState::Aborted: return "Aborted";
    case RunState::Complete: return "Complete";
  }
  return "?";
}

namespace {

using Clock = std::chrono::steady_clock;
using wire::probe::DataFrame;
constexpr double kPi = std::numbers::pi;
double to_deg(double rad) { return rad * 180.0 / kPi; }

/// The data of an attempt is not good enough to keep: acquire the step again at once.
struct Reacquire {
  std::string why;
};

/// The operator gave up (declined a flip or a recovery): the run stops, resumable.
struct OperatorStopped {
  std::string why = "stopped by the operator";
};

std::string format(double v, int precision = 3) {
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(precision);
  s << v;
  return s.str();
}

/// Duration of a trapezoidal move of `distance` at peak `rate` and `accel` (the stand's profile).
double profile_duration(double distance, double rate, double accel) {
  const double d = std::abs(distance);
  if (d < rate * rate / accel) return 2.0 * std::sqrt(d / accel);
  return 2.0 * rate / accel + (d - rate * rate / accel) / rate;
}

}  // namespace

class Sequencer::Impl {
 public:
  Impl(Sequencer& s, const calib::Plan& plan, std::int64_t run, const model::Site& site)
      : s_(s), plan_(plan), run_(run), site_(site), dt_(1.0 / plan.sample_rate), start_(Clock::now()) {}

  RunState run() {
    step_count_ = plan_.steps.size();
    std::size_t step = s_.store_.first_incomplete_step(run_);
    if (step >= step_count_) return finish(RunState::Complete, "every step is already complete");
    log(step == 0 ? "run " + std::to_string(run_) + ": " + std::to_string(step_count_) + " steps"
                  : "run " + std::to_string(run_) + ": resuming at step " + std::to_string(step + 1) + " of " +
                        std::to_string(step_count_));
    try {
      try {
        bring_up();
      } catch (const TurntableError& e) {
        recover(e.what());
      } catch (const ProbeLinkError& e) {
        recover(e.what());
      }
      while (step < step_count_) {
        if (execute_with_recovery(step)) ++step;
      }
    } catch (const OperatorStopped& stopped) {
      flush();
      s_.stand_.quick_stop_all();
      return finish(RunState::Held, stopped.why + "; continue with --resume");
    } catch (...) {
      // Anything else (a store that cannot be written, an operator script that failed): keep
      // what can be kept, make the stand safe, leave the run resumable, and let the caller report.
      try {
        flush();
      } catch (...) {
      }
      s_.stand_.quick_stop_all();
      try {
        s_.store_.set_status(run_, RunStatus::Held);
      } catch (...) {
      }
      throw;
    }
    s_.stand_.quick_stop_all();
    const double total = static_cast<double>(frames_seen_) * dt_, acquired = dwell_time_ + turn_time_ + record_time_;
    log("probe time " + format(total, 1) + " s: static dwell " + format(dwell_time_, 1) + " s, turn windows " + format(turn_time_, 1) +
        " s, noise records " + format(record_time_, 1) + " s; bench overhead ratio " + format(acquired > 0 ? total / acquired : 0.0, 3) + " (to the static dwell alone " +
        format(dwell_time_ > 0 ? total / dwell_time_ : 0.0, 3) + ")");
    return finish(RunState::Complete, "all " + std::to_string(step_count_) + " steps complete");
  }

 private:
  // ---- state and messages ------------------------------------------------------------------

  void enter(RunState state, const std::string& what) {
    if (state != s_.state_) {
      const std::string line = std::string(to_string(s_.state_)) + " -> " + to_string(state) + (what.empty() ? "" : ": " + what);
      s_.state_ = state;
      log(line);
    }
    report();
  }

  void log(const std::string& line) {
    s_.store_.log_event(run_, line);
    if (s_.log_) s_.log_(line);
  }

  RunState finish(RunState state, const std::string& what) {
    enter(state, what);
    s_.store_.set_status(run_, state == RunState::Complete  ? RunStatus::Complete
                               : state == RunState::Aborted ? RunStatus::Aborted
                                                            : RunStatus::Held);
    return state;
  }

  void report() {
    if (!s_.progress_) return;
    Progress p;
    p.state = s_.state_;
    p.step = step_;
    p.step_count = step_count_;
    p.position = position_;
    p.heading_deg = heading_deg_;
    p.table_angle_deg = cache_.axes.empty() ? 0.0 : to_deg(cache_.axes[0].position);
    p.frames = step_frames_;
    p.frames_wanted = step_frames_wanted_;
    p.elapsed_s = std::chrono::duration<double>(Clock::now() - start_).count();
    // ETA: the probe time still to run, at the wall/probe ratio seen so far.
    const double done = probe_time_done();
    const double left = probe_time_left();
    p.eta_s = done > 0.0 && frames_seen_ > 0 ? left * p.elapsed_s / (static_cast<double>(frames_seen_) * dt_) : 0.0;
    s_.progress_(p);
  }

  double probe_time_done() const { return static_cast<double>(frames_seen_) * dt_; }
  double probe_time_left() const {
    double t = 0.0;
    for (std::size_t i = step_; i < step_count_; ++i) {
      if (const auto* st = std::get_if<calib::StaticStep>(&plan_.steps[i])) t += st->settle + static_cast<double>(st->dwell_frames) * dt_ + 5.0;
      else if (const auto* re = std::get_if<calib::RecordStep>(&plan_.steps[i])) t += re->settle + static_cast<double>(re->frames) * dt_ + 5.0;
      else {
        const auto& tu = std::get<calib::TurnStep>(plan_.steps[i]);
        t += tu.settle + profile_duration(tu.angle, tu.rate, tu.accel) + 2.0 * static_cast<double>(tu.margin_frames) * dt_;
      }
    }
    return std::max(0.0, t - static_cast<double>(step_frames_) * dt_);
  }

  // ---- frames and the stand ----------------------------------------------------------------

  DataFrame pump() {
    if (s_.options_.stop_request && s_.options_.stop_request->load()) {
      flush();
      attempt_open_ = false;
      throw OperatorStopped{"interrupted (signal)"};
    }
    std::optional<DataFrame> f = s_.probe_.next_frame(s_.options_.probe_timeout);
    if (!f)
      throw ProbeLinkError(ProbeLinkError::Kind::Timeout, "probe " + s_.probe_.describe() + " stalled: no frame for " +
                                                              std::to_string(s_.options_.probe_timeout.count()) + " ms");
    if (attempt_open_) {
      buffer_.push_back(*f);
      if (buffer_.size() >= s_.options_.flush_frames) flush();
    }
    ++frames_seen_;
    if (Clock::now() - last_poll_ >= s_.options_.poll_period) poll_stand();
    if (frames_seen_ % 10 == 0) report();
    return *f;
  }

  void flush() {
    if (!attempt_open_ || buffer_.empty()) return;
    s_.store_.append_frames(run_, step_, attempt_, buffer_);
    buffer_.clear();
  }

  /// Feeds the watchdog, reads the stand and refuses to go on with a fault, an e-stop or an axis
  /// that lost its homing (a controller restart).
  void poll_stand() {
    last_poll_ = Clock::now();
    s_.stand_.kick_watchdog();
    cache_ = s_.stand_.read_state();
    if (cache_.estop)
      throw TurntableError(TurntableError::Kind::Fault, "e-stop on " + s_.stand_.describe() +
                                                            ": make the stand safe and release the e-stop button; "
                                                            "continuing resets the controller's e-stop latch");
    for (std::size_t a = 0; a < cache_.axes.size(); ++a) {
      const AxisState& ax = cache_.axes[a];
      if (ax.estop)
        throw TurntableError(TurntableError::Kind::Fault, "e-stop on " + s_.stand_.describe() + " axis " + std::to_string(a) +
                                                              ": make the stand safe, release and reset the e-stop");
      if (ax.fault || ax.watchdog_tripped)
        throw TurntableError(TurntableError::Kind::Fault, "stand axis " + std::to_string(a) + " faulted (code " +
                                                              std::to_string(ax.fault_code) + ") on " + s_.stand_.describe());
      if (homed_ && !ax.homed)
        throw TurntableError(TurntableError::Kind::Fault, "stand axis " + std::to_string(a) +
                                                              " is no longer homed (controller restart?) on " + s_.stand_.describe());
      if (!std::isfinite(ax.position))
        throw TurntableError(TurntableError::Kind::BadValue, "stand axis " + std::to_string(a) + " reports a non-finite position");
    }
  }

  /// Consumes frames until every axis in `targets` is at rest in position at its target.
  void wait_in_position(const std::vector<std::pair<int, double>>& targets, const char* what) {
    poll_stand();
    const std::size_t limit = static_cast<std::size_t>(std::ceil(s_.options_.move_timeout_s / dt_));
    for (std::size_t k = 0;; ++k) {
      bool done = true;
      for (const auto& [axis, target] : targets) {
        const AxisState& a = cache_.axes.at(static_cast<std::size_t>(axis));
        done = done && !a.moving && a.in_position && std::abs(a.position - target) < 1e-3;
      }
      if (done) return;
      if (k > limit)
        throw TurntableError(TurntableError::Kind::Fault, std::string(what) + " did not finish within " +
                                                              format(s_.options_.move_timeout_s, 0) + " s of probe time");
      pump();
    }
  }

  // ---- bring-up and recovery ---------------------------------------------------------------

  void bring_up() {
    enter(RunState::Connecting, s_.stand_.describe() + ", probe " + s_.probe_.describe());
    connect_stand();
    if (s_.stand_.axis_count() != 1 && s_.stand_.axis_count() != 3)
      throw TurntableError(TurntableError::Kind::Protocol, "stand reports " + std::to_string(s_.stand_.axis_count()) + " axes (1 or 3 expected)");
    s_.probe_.open();
    const wire::probe::Identity id = s_.probe_.identify(s_.options_.command_timeout);
    const auto rate = static_cast<std::uint16_t>(std::lround(plan_.sample_rate));
    if (std::abs(plan_.sample_rate - rate) > 1e-9 || rate == 0)
      throw ProbeLinkError(ProbeLinkError::Kind::Refused, "plan " + plan_.source + ": sample_rate_hz " + format(plan_.sample_rate) +
                                                              " is not a whole number of Hz the probe can be set to");
    if (id.sample_rate_hz != rate) s_.probe_.set_rate(rate, s_.options_.command_timeout);
    s_.probe_.start_stream(s_.options_.command_timeout);
    home_all();
  }

  /// Connects the stand; one that lost its homing (a controller restart) is re-homed next anyway.
  void connect_stand() {
    try {
      s_.stand_.connect();
    } catch (const TurntableError& e) {
      if (e.kind() != TurntableError::Kind::NotHomed) throw;
      log(std::string("stand: ") + e.what() + "; homing again");
    }
  }

  void home_all() {
    enter(RunState::Homing, "");
    homed_ = false;
    cache_ = s_.stand_.read_state();
    for (int a = 0; a < s_.stand_.axis_count(); ++a) {
      const AxisState& ax = cache_.axes.at(static_cast<std::size_t>(a));
      if (ax.fault) s_.stand_.reset_fault(a);
      s_.stand_.enable(a);
      if (!ax.homed) s_.stand_.home(a);
    }
    const std::size_t limit = static_cast<std::size_t>(std::ceil(s_.options_.home_timeout_s / dt_));
    for (std::size_t k = 0;; ++k) {
      poll_stand();
      bool all = true;
      for (const AxisState& ax : cache_.axes) all = all && ax.homed && !ax.homing && !ax.moving;
      if (all) break;
      if (k > limit) throw TurntableError(TurntableError::Kind::Fault, "homing did not finish within " + format(s_.options_.home_timeout_s, 0) + " s");
      pump();
    }
    homed_ = true;
    known_up_.reset();  // after homing (or a restart) the pose must be checked again
  }

  /// Puts the stand back in a state to acquire after `problem`, if the operator agrees.
  void recover(const std::string& problem) {
    s_.stand_.quick_stop_all();
    enter(RunState::Held, problem);
    attempt_open_ = false;
    for (;;) {
      if (!s_.operator_.request_recovery(problem)) throw OperatorStopped{};
      try {
        enter(RunState::Connecting, "reconnecting after: " + problem);
        s_.stand_.disconnect();
        connect_stand();
        // The operator has made the stand safe and said so: reset a latched e-stop.
        if (const TurntableState st = s_.stand_.read_state(); st.estop ||
            std::any_of(st.axes.begin(), st.axes.end(), [](const AxisState& a) { return a.estop; })) {
          log("releasing the stand's e-stop latch");
          s_.stand_.release_estop();
        }
        s_.probe_.close();
        s_.probe_.open();
        (void)s_.probe_.identify(s_.options_.command_timeout);
        s_.probe_.set_rate(static_cast<std::uint16_t>(std::lround(plan_.sample_rate)), s_.options_.command_timeout);
        s_.probe_.start_stream(s_.options_.command_timeout);
        home_all();
        return;
      } catch (const TurntableError& e) {
        enter(RunState::Held, e.what());
      } catch (const ProbeLinkError& e) {
        enter(RunState::Held, e.what());
      }
    }
  }

  // ---- steps -------------------------------------------------------------------------------

  /// One step, acquired again after bad data and after recoveries. True when it is committed.
  bool execute_with_recovery(std::size_t step) {
    step_ = step;
    int bad_data = 0;
    for (;;) {
      try {
        StepRecord record = execute(step);
        s_.store_.complete_step(run_, record);
        if (record.noise_record) record_time_ += std::get<calib::StaticPoint>(record.summary).duration;
        else if (const auto* p = std::get_if<calib::StaticPoint>(&record.summary)) dwell_time_ += p->duration;
        else turn_time_ += std::get<calib::RateTurn>(record.summary).duration;
        log("step " + std::to_string(step + 1) + " complete (attempt " + std::to_string(attempt_) + ")");
        return true;
      } catch (const Reacquire& r) {
        flush();
        attempt_open_ = false;
        log("step " + std::to_string(step + 1) + " attempt " + std::to_string(attempt_) + " not kept: " + r.why);
        if (++bad_data >= s_.options_.max_attempts) {
          recover("step " + std::to_string(step + 1) + ": " + std::to_string(bad_data) + " attempts not kept, the last: " + r.why);
          bad_data = 0;
        }
      } catch (const TurntableError& e) {
        flush_quietly();
        recover(e.what());
      } catch (const ProbeLinkError& e) {
        flush_quietly();
        recover(e.what());
      }
    }
  }

  void flush_quietly() {
    try {
      flush();
    } catch (const StoreError&) {
      throw;  // losing frames is never quiet
    }
    attempt_open_ = false;
  }

  void open_attempt(std::size_t step) {
    attempt_ = s_.store_.attempts(run_, step);
    buffer_.clear();
    attempt_open_ = true;
    step_frames_ = 0;
    step_frames_wanted_ = 0;
  }

  StepRecord execute(std::size_t step) {
    open_attempt(step);
    if (const auto* st = std::get_if<calib::StaticStep>(&plan_.steps[step])) return static_point(step, *st);
    if (const auto* re = std::get_if<calib::RecordStep>(&plan_.steps[step])) return noise_record(step, *re);
    return rate_turn(step, std::get<calib::TurnStep>(plan_.steps[step]));
  }

  /// Moves to `up` (and `heading` if given) and checks the orientation from the accelerometers.
  void pose(model::UpAxis up, std::optional<double> heading) {
    position_ = model::to_string(up);
    heading_deg_ = heading ? std::optional<double>(to_deg(*heading)) : std::nullopt;
    std::vector<std::pair<int, double>> targets;
    poll_stand();
    if (s_.stand_.axis_count() == 3) {
      const model::StandPose p = model::stand_pose_for(up);
      if (std::abs(cache_.axes[1].position - p.inclination) > 1e-3) targets.emplace_back(1, p.inclination);
      // The toolface turns freely: take the equivalent angle nearest to where it is, within one
      // turn of zero (least motion, no cable wind-up).
      const double here = cache_.axes[2].position;
      double toolface = p.toolface + 2.0 * kPi * std::round((here - p.toolface) / (2.0 * kPi));
      if (toolface > 2.0 * kPi) toolface -= 2.0 * kPi;
      if (toolface < -2.0 * kPi) toolface += 2.0 * kPi;
      if (std::abs(here - toolface) > 1e-3) targets.emplace_back(2, toolface);
    }
    if (heading && std::abs(cache_.axes[0].position - *heading) > 1e-3) targets.emplace_back(0, *heading);
    if (!targets.empty()) {
      enter(RunState::Moving, position_ + (heading ? " at " + format(to_deg(*heading), 1) + " deg" : ""));
      for (const auto& [axis, target] : targets) s_.stand_.move_to(axis, target);
      wait_in_position(targets, "the move");
    }
    if (known_up_ == up) return;
    if (s_.stand_.axis_count() == 1) {
      flip_to(up);
    } else {
      const std::string seen = check_orientation(up, false);
      if (!seen.empty())
        throw TurntableError(TurntableError::Kind::Fault, "the stand's pose for " + model::to_string(up) + " up has " + seen +
                                                              ": check the probe's mounting on the stand");
    }
    known_up_ = up;
  }

  void flip_to(model::UpAxis up) {
    std::string seen = check_orientation(up, true);
    while (!seen.empty()) {
      const std::string instructions = "mount the fixture with the probe's " + model::to_string(up) +
                                       " axis up (the accelerometers see " + seen + ")";
      enter(RunState::AwaitingOperator, instructions);
      if (!ask_flip(up, instructions)) throw OperatorStopped{};
      seen = check_orientation(up, true);
      if (!seen.empty()) log("wrong flip: expected " + model::to_string(up) + " up, the accelerometers see " + seen);
    }
  }

  /// Asks for a flip. With `operator_thread`, the question waits on its own thread while this one
  /// goes on reading frames (into the attempt: nothing is lost, and the link never backs up with
  /// frames from before or during the flip) and feeding the stand's watchdog.
  bool ask_flip(model::UpAxis up, const std::string& instructions) {
    if (!s_.options_.operator_thread) return s_.operator_.request_flip(up, instructions);
    std::future<bool> answer = std::async(std::launch::async, [&] { return s_.operator_.request_flip(up, instructions); });
    while (answer.wait_for(std::chrono::seconds(0)) != std::future_status::ready) pump();
    return answer.get();
  }

  /// Empty if the accelerometers agree `up` is up; otherwise what they see ("−Y up", "no axis up").
  std::string check_orientation(model::UpAxis up, bool after_hand_flip) {
    if (after_hand_flip) settle_frames(static_cast<std::size_t>(std::ceil(1.0 / dt_)));  // let the fixture come to rest
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    for (std::size_t k = 0; k < s_.options_.check_frames; ++k) {
      const DataFrame f = pump();
      for (int i = 0; i < 3; ++i) sum[i] += f.accel[static_cast<std::size_t>(i)];
    }
    const model::NominalScales nominal;
    const double g = site_.gravity();
    const Eigen::Vector3d f = sum / (static_cast<double>(s_.options_.check_frames) * dt_ * nominal.accel * g);  // in g
    Eigen::Index k = 0;
    f.cwiseAbs().maxCoeff(&k);
    const double tol = s_.options_.orientation_tolerance;
    const model::UpAxis seen_up = f[k] > 0 ? static_cast<model::UpAxis>(k) : static_cast<model::UpAxis>(k + 3);
    bool ok = seen_up == up && std::abs(std::abs(f[k]) - 1.0) < tol;
    for (int i = 0; i < 3; ++i)
      if (i != k) ok = ok && std::abs(f[i]) < tol;
    if (ok) return {};
    if (std::abs(std::abs(f[k]) - 1.0) >= tol) return "no axis up (" + format(f[0]) + ", " + format(f[1]) + ", " + format(f[2]) + " g)";
    return model::to_string(seen_up) + " up";
  }

  void settle_frames(std::size_t frames) {
    for (std::size_t k = 0; k < frames; ++k) pump();
  }

  void settle(double seconds) {
    enter(RunState::Settling, format(seconds, 1) + " s");
    settle_frames(static_cast<std::size_t>(std::ceil(seconds / dt_ - 1e-9)));
  }

  calib::StandAngles angles() const {
    calib::StandAngles a;
    a.azimuth = cache_.axes[0].position;
    if (cache_.axes.size() == 3) {
      a.inclination = cache_.axes[1].position;
      a.toolface = cache_.axes[2].position;
    }
    return a;
  }

  static std::uint64_t gap(std::uint32_t previous, std::uint32_t next) {
    return static_cast<std::uint32_t>(next - previous - 1u);
  }

  /// Frame `k` of an acquisition: its sequence range, gaps, and (first frame) its start time.
  void track(StepRecord& r, const DataFrame& f, std::size_t k, double& start_time) const {
    if (k == 0) {
      r.first_sequence = f.sequence;
      start_time = static_cast<double>(f.time_us) * 1e-6 - dt_;
    } else {
      r.frames_missing += gap(static_cast<std::uint32_t>(r.last_sequence), f.sequence);
    }
    r.last_sequence = f.sequence;
  }

  void check_health(StepRecord& r, const wire::probe::DecoderStats& before) {
    const wire::probe::DecoderStats after = s_.probe_.stats();
    r.crc_errors = (after.crc_errors - before.crc_errors) + (after.malformed - before.malformed);
    if (r.frames_missing > 0) throw Reacquire{std::to_string(r.frames_missing) + " frames missing in the probe's sequence"};
    if (r.crc_errors > s_.options_.max_crc_errors_per_point)
      throw Reacquire{std::to_string(r.crc_errors) + " corrupted frames (limit " + std::to_string(s_.options_.max_crc_errors_per_point) + ")"};
  }

  StepRecord static_point(std::size_t step, const calib::StaticStep& st) {
    return dwell(step, st.up, st.heading, st.settle, st.dwell_frames, "");
  }

  /// A plan's static record for the noise analysis: acquired like a static point (all its frames
  /// are in the store), summarised, but not an observation for the solvers.
  StepRecord noise_record(std::size_t step, const calib::RecordStep& re) {
    StepRecord r = dwell(step, re.up, re.heading, re.settle, re.frames, re.label);
    r.noise_record = true;
    return r;
  }

  StepRecord dwell(std::size_t step, model::UpAxis up, double heading, double settle_s, std::size_t frames,
                   const std::string& label) {
    pose(up, heading);
    settle(settle_s);
    enter(RunState::Acquiring, position_ + " at " + format(to_deg(heading), 1) + " deg, " + std::to_string(frames) + " frames" +
                                   (label.empty() ? "" : " (noise record '" + label + "')"));
    poll_stand();
    const calib::StandAngles start = angles();
    const wire::probe::DecoderStats before = s_.probe_.stats();
    StepRecord r;
    r.index = step;
    r.attempt = attempt_;
    calib::StaticPoint p;
    p.up = up;
    p.heading = heading;
    calib::StaticAccumulator acc;
    step_frames_wanted_ = frames;
    for (std::size_t k = 0; k < frames; ++k) {
      const DataFrame f = pump();
      track(r, f, k, p.start_time);
      acc.add(dt_, Eigen::Vector3d(f.gyro[0], f.gyro[1], f.gyro[2]), Eigen::Vector3d(f.accel[0], f.accel[1], f.accel[2]),
              0.01 * f.gyro_temperature_cdeg);
      step_frames_ = k + 1;
    }
    poll_stand();
    const calib::StandAngles end = angles();
    const double creep = std::max({std::abs(end.azimuth - start.azimuth), std::abs(end.inclination - start.inclination),
                                   std::abs(end.toolface - start.toolface)});
    if (creep > s_.options_.stand_still_tolerance)
      throw Reacquire{"the stand moved " + format(to_deg(creep) * 3600.0, 1) + " arcsec during the dwell"};
    check_health(r, before);
    acc.finish(p);
    p.encoder.azimuth = 0.5 * (start.azimuth + end.azimuth);
    p.encoder.inclination = 0.5 * (start.inclination + end.inclination);
    p.encoder.toolface = 0.5 * (start.toolface + end.toolface);
    r.summary = p;
    flush();
    attempt_open_ = false;
    return r;
  }

  StepRecord rate_turn(std::size_t step, const calib::TurnStep& t) {
    // A turn acquired again starts where its first attempt started (the table goes back), so
    // retries never wind the azimuth further; the first attempt starts where the table is.
    const auto first = turn_start_.find(step);
    pose(t.up, first != turn_start_.end() ? std::optional<double>(first->second) : std::nullopt);
    if (first == turn_start_.end()) turn_start_[step] = cache_.axes[0].position;
    settle(t.settle);
    enter(RunState::Turning, position_ + " up, " + format(to_deg(t.angle), 0) + " deg");
    poll_stand();
    const calib::StandAngles start = angles();
    const std::int32_t start_counts = cache_.axes[0].encoder_counts;
    const double target = start.azimuth + t.angle;
    const auto motion_frames = static_cast<std::size_t>(std::ceil(profile_duration(t.angle, t.rate, t.accel) / dt_));
    const auto slack = static_cast<std::size_t>(std::ceil(s_.options_.turn_slack_s / dt_));
    const std::size_t window = motion_frames + 2 * t.margin_frames + 1 + slack;
    const std::size_t limit = static_cast<std::size_t>(std::ceil(s_.options_.move_timeout_s / dt_));
    const wire::probe::DecoderStats before = s_.probe_.stats();

    StepRecord r;
    r.index = step;
    r.attempt = attempt_;
    calib::RateTurn turn;
    turn.up = t.up;
    turn.encoder = start;
    turn.peak_rate = t.rate;
    turn.accel = t.accel;
    std::array<std::int64_t, 3> gyro{}, accel{};
    std::optional<std::size_t> stopped_at;
    step_frames_wanted_ = window;
    std::size_t k = 0;
    for (;; ++k) {
      if (k == t.margin_frames) {
        s_.stand_.move_to(0, target, t.rate, t.accel);
        turn.motion_start = static_cast<double>(k) * dt_;
        poll_stand();
      }
      const DataFrame f = pump();
      track(r, f, k, turn.start_time);
      for (std::size_t i = 0; i < 3; ++i) {
        gyro[i] += f.gyro[i];
        accel[i] += f.accel[i];
      }
      step_frames_ = k + 1;
      if (k >= t.margin_frames && !stopped_at) {
        const AxisState& az = cache_.axes[0];
        if (!az.moving && az.in_position && std::abs(az.position - target) < 1e-3) stopped_at = k;
      }
      if (stopped_at && k + 1 >= window && k >= *stopped_at + t.margin_frames) {
        if (k + 1 > window)
          log("turn window " + std::to_string(k + 1 - window) + " frames longer than planned (the stand came to rest late); "
              "the full fit models it, the closed form assumes equal windows");
        break;
      }
      if (k > limit) throw TurntableError(TurntableError::Kind::Fault, "the turn did not finish within " + format(s_.options_.move_timeout_s, 0) + " s");
    }
    poll_stand();
    check_health(r, before);
    turn.samples = k + 1;
    turn.duration = static_cast<double>(turn.samples) * dt_;
    turn.angle = cache_.axes[0].position - start.azimuth;
    if (cache_.counts_per_rev > 0) {
      // Exact: the raw counts' difference (modulo 2^32), not two float positions.
      const auto counts = static_cast<std::int32_t>(static_cast<std::uint32_t>(cache_.axes[0].encoder_counts) -
                                                    static_cast<std::uint32_t>(start_counts));
      const double exact = 2.0 * kPi * static_cast<double>(counts) / static_cast<double>(cache_.counts_per_rev);
      if (std::abs(exact - turn.angle) < 1e-3) turn.angle = exact;  // else the counts wrapped more than once
    }
    for (int i = 0; i < 3; ++i) {
      turn.gyro_counts[i] = static_cast<double>(gyro[static_cast<std::size_t>(i)]);
      turn.accel_counts[i] = static_cast<double>(accel[static_cast<std::size_t>(i)]);
    }
    r.summary = turn;
    flush();
    attempt_open_ = false;
    return r;
  }

  Sequencer& s_;
  const calib::Plan& plan_;
  std::int64_t run_;
  model::Site site_;
  double dt_;
  Clock::time_point start_;
  Clock::time_point last_poll_{};
  TurntableState cache_;
  bool homed_ = false;
  std::optional<model::UpAxis> known_up_;
  std::size_t step_ = 0, step_count_ = 0;
  int attempt_ = 0;
  bool attempt_open_ = false;
  std::vector<DataFrame> buffer_;
  std::size_t frames_seen_ = 0, step_frames_ = 0, step_frames_wanted_ = 0;
  std::string position_;
  std::optional<double> heading_deg_;
  double dwell_time_ = 0.0, turn_time_ = 0.0, record_time_ = 0.0;  // probe time of the kept acquisitions
  std::map<std::size_t, double> turn_start_;  // azimuth at the start of each turn's first attempt
};

Sequencer::Sequencer(Turntable& stand, ProbeLink& probe, RunStore& store, Operator& op, SequencerOptions options,
                     ProgressSink progress, LogSink log)
    : stand_(stand), probe_(probe), store_(store), operator_(op), options_(options), progress_(std::move(progress)),
      log_(std::move(log)) {}

RunState Sequencer::run(const calib::Plan& plan, std::int64_t run, const model::Site& site) {
  if (!(plan.sample_rate > 0.0)) throw std::invalid_argument("plan " + plan.source + ": no sample rate");
  Impl impl(*this, plan, run, site);
  return impl.run();
}

}  // namespace fogcal::bench
