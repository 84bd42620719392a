#include "fogcal/bench/sequencer.hpp"

#include <algorithm>
#include <cmath>
#include <deque>
#include <future>
#include <map>
#include <sstream>
#include <vector>

#include "fogcal/bench/frame_check.hpp"
#include "fogcal/bench/plan_file.hpp"
#include "fogcal/bench/probe_clock.hpp"
#include "fogcal/bench/wiring_check.hpp"
#include "fogcal/calib/observations.hpp"
#include "fogcal/calib/stand_time.hpp"
#include "fogcal/model/stand.hpp"
#include "fogcal/wire/stand_registers.hpp"

namespace fogcal::bench {

const char* to_string(RunState s) {
  switch (s) {
    case RunState::Idle: return "Idle";
    case RunState::Connecting: return "Connecting";
    case RunState::Homing: return "Homing";
    case RunState::Soaking: return "Soaking";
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
using units::kPi;
double to_deg(double rad) { return rad / units::kDeg; }

/// The data of an attempt is not good enough to keep: acquire the step again at once.
struct Reacquire {
  std::string why;
};

/// The bench is wired wrongly (docs/sequencer.md §Wiring): acquiring again would not help; the
/// run is held with what was seen and its likely cause.
struct WiringFault {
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

using calib::profile_duration;

double probe_seconds(const DataFrame& f) { return static_cast<double>(f.time_us) * 1e-6; }

model::UpAxis up_of(const calib::PlanStep& step) {
  return std::visit([](const auto& s) { return s.up; }, step);
}

/// A stand poll: what it said, and when (host clock) it was asked and answered.
struct Poll {
  TurntableState state;
  double sent = 0.0, replied = 0.0;
};

}  // namespace

class Sequencer::Impl {
 public:
  Impl(Sequencer& s, const calib::Plan& plan, std::int64_t run, const model::Site& site)
      : s_(s), plan_(plan), run_(run), site_(site), dt_(1.0 / plan.sample_rate), start_(Clock::now()),
        limits_(frame_limits(dt_, s.options_.probe_type.nominal(), s.options_.gyro_limit, s.options_.accel_limit,
                             s.options_.rest_rate)),
        reader_(s.probe_, s.options_.clock, s.options_.probe_timeout, s.options_.reader_thread, s.options_.probe_type) {
    // Positions in the order the plan first takes them, for "position 2 of 6".
    for (const calib::PlanStep& step : plan_.steps)
      if (std::find(positions_.begin(), positions_.end(), up_of(step)) == positions_.end()) positions_.push_back(up_of(step));
  }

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
      } catch (const DeviceError& e) {  // the stand, the probe's link or the chamber
        recover(e.what());
      }
      while (step < step_count_) {
        if (execute_with_recovery(step)) ++step;
      }
    } catch (const OperatorStopped& stopped) {
      keep_what_was_read();
      s_.stand_.quick_stop_all();
      return finish(RunState::Held, stopped.why + "; continue with --resume");
    } catch (...) {
      // Anything else (a store that cannot be written, an operator script that failed): keep
      // what can be kept, make the stand safe, leave the run resumable, and let the caller report.
      try {
        keep_what_was_read();
      } catch (...) {
      }
      s_.stand_.quick_stop_all();
      try {
        s_.store_.set_status(run_, RunStatus::Held);
      } catch (...) {
      }
      throw;
    }
    reader_.stop();
    s_.stand_.quick_stop_all();
    stop_chamber();
    const double total = static_cast<double>(frames_seen_) * dt_,
                 acquired = dwell_time_ + turn_time_ + record_time_ + station_time_;
    log("probe time " + format(total, 1) + " s: static dwell " + format(dwell_time_, 1) + " s, turn windows " + format(turn_time_, 1) +
        " s, noise records " + format(record_time_, 1) + " s" +
        (station_time_ > 0 ? ", verification stations " + format(station_time_, 1) + " s" : std::string()) +
        (soak_time_ > 0 ? ", soaks " + format(soak_time_, 1) + " s" : std::string()) + "; bench overhead ratio " + format(acquired > 0 ? total / acquired : 0.0, 3) + " (to the static dwell alone " +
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

  void log(const std::string& line, LogLevel level = LogLevel::Info) {
    s_.store_.log_event(run_, line);
    if (s_.log_) s_.log_(level, line);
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
    // ETA: the probe time still to run at the wall/probe ratio seen so far (the probe streams
    // while the operator flips, so the ratio holds through the flips), plus the flips still to
    // come at the operator's pace.
    const double probe_done = static_cast<double>(frames_seen_) * dt_;
    const double ratio = probe_done > 0.0 ? p.elapsed_s / probe_done : 0.0;
    const double per_flip = flips_ > 0 ? flip_wall_s_ / static_cast<double>(flips_) : 30.0;
    p.eta_s = probe_done > 0.0 ? probe_time_left() * ratio + static_cast<double>(flips_left()) * per_flip : 0.0;
    if (const int k = plan_.temperature_of(step_); k >= 0) p.set_point_degc = plan_.temperatures[static_cast<std::size_t>(k)].set_point_degc;
    p.block_degc = block_degc_;
    p.block_rate_degc_per_min = block_rate_ * 60.0;
    s_.progress_(p);
  }

  double probe_time_left() const {
    double t = 0.0;
    for (std::size_t i = step_; i < step_count_; ++i) {
      if (const auto* st = std::get_if<calib::StaticStep>(&plan_.steps[i])) t += st->settle + static_cast<double>(st->dwell_frames) * dt_ + 5.0;
      else if (const auto* re = std::get_if<calib::RecordStep>(&plan_.steps[i])) t += re->settle + static_cast<double>(re->frames) * dt_ + 5.0;
      else if (const auto* sn = std::get_if<calib::StationStep>(&plan_.steps[i])) t += sn->settle + static_cast<double>(sn->dwell_frames) * dt_ + 5.0;
      else {
        const auto& tu = std::get<calib::TurnStep>(plan_.steps[i]);
        t += tu.settle + profile_duration(tu.angle, tu.rate, tu.accel) + 2.0 * static_cast<double>(tu.margin_frames) * dt_;
      }
    }
    return std::max(0.0, t - static_cast<double>(step_frames_) * dt_) + soak_time_left();
  }

  /// Probe time of the soaks still to come (the one under way included): each the ramp from the
  /// temperature before it at the chamber's maximum ramp plus its stable time, scaled by how
  /// long the soaks done so far took against that estimate (the block's lag is not known before).
  double soak_time_left() const {
    if (plan_.temperatures.empty()) return 0.0;
    const double ramp = s_.chamber_ ? s_.chamber_->limits().max_ramp_degc_per_min / 60.0 : 0.0;
    auto estimate = [&](std::size_t k, double from) {
      const calib::TemperatureStage& st = plan_.temperatures[k];
      return (ramp > 0.0 ? std::abs(st.set_point_degc - from) / ramp : 0.0) + st.stable_for;
    };
    const double learned = soak_estimated_ > 0.0 ? soak_time_ / soak_estimated_ : 1.0;
    const int now = plan_.temperature_of(step_);
    double t = 0.0, from = std::isfinite(block_degc_) ? block_degc_ : plan_.temperatures.front().set_point_degc;
    for (std::size_t k = static_cast<std::size_t>(std::max(now, 0)); k < plan_.temperatures.size(); ++k) {
      if (static_cast<int>(k) == now && soaked_ == now) {
        from = plan_.temperatures[k].set_point_degc;
        continue;
      }
      double left = estimate(k, from) * learned;
      if (static_cast<int>(k) == now && soaking_) left = std::max(0.0, left - (last_probe_s_ - soak_start_));
      t += left;
      from = plan_.temperatures[k].set_point_degc;
    }
    return t;
  }

  /// Hand flips still to come on a single-axis table (including the one under way, if asked).
  std::size_t flips_left() const {
    if (cache_.axes.size() != 1) return 0;
    std::size_t n = 0;
    std::optional<model::UpAxis> up = known_up_;
    for (std::size_t i = step_; i < step_count_; ++i) {
      const model::UpAxis next = up_of(plan_.steps[i]);
      if (up != next) ++n;
      up = next;
    }
    return n;
  }

  std::string position_name(model::UpAxis up) const {
    const auto it = std::find(positions_.begin(), positions_.end(), up);
    return "position " + std::to_string(it - positions_.begin() + 1) + " of " + std::to_string(positions_.size()) + " (" +
           model::to_string(up) + " up)";
  }

  // ---- frames, time and the stand ------------------------------------------------------------

  double host_now() const { return s_.options_.clock(); }

  /// The next frame off the link (every frame goes into the open attempt, so nothing read is
  /// lost), polling the stand and feeding its watchdog on schedule meanwhile.
  ReceivedFrame pump() {
    for (;;) {
      if (s_.options_.stop_request && s_.options_.stop_request->load()) {
        keep_what_was_read();
        attempt_open_ = false;
        throw OperatorStopped{"interrupted (signal)"};
      }
      auto until_poll = s_.options_.poll_period - std::chrono::duration_cast<std::chrono::milliseconds>(Clock::now() - last_poll_);
      if (until_poll <= std::chrono::milliseconds(0)) {
        poll_stand();
        until_poll = s_.options_.poll_period;
      }
      if (chamber_active_ && Clock::now() - last_chamber_poll_ >= s_.options_.chamber_poll_period) poll_chamber();
      if (std::optional<ReceivedFrame> r = reader_.next(std::max(until_poll, std::chrono::milliseconds(1)))) {
        take(*r);
        if (frames_seen_ % 10 == 0) report();
        return *r;
      }
    }
  }

  /// Books a frame read off the link: into the attempt and the clock.
  void take(const ReceivedFrame& r) {
    if (attempt_open_) {
      attitude_.insert(attitude_.end(), r.attitude.begin(), r.attitude.end());
      buffer_.push_back(r.frame);
      if (buffer_.size() >= s_.options_.flush_frames) flush();
    }
    // Only frames that follow the one before in sequence and time date the probe's clock: one
    // absurd time must not stop it (a probe that restarted is found out by the steps timing out,
    // and the recovery starts a new clock).
    if (!clock_frames_.check(r.frame)) clock_.add(probe_seconds(r.frame), r.received);
    stats_before_ = stats_;
    stats_ = r.stats;
    ++frames_seen_;
    block_degc_ = r.frame.block_temperature_degc();
    last_probe_s_ = probe_seconds(r.frame);
  }

  void flush() {
    if (!attempt_open_) return;
    if (!buffer_.empty()) s_.store_.append_frames(run_, step_, attempt_, buffer_);
    buffer_.clear();
    // The probe's attitude frames after the data frames they follow (docs/probe-protocol.md).
    if (!attitude_.empty()) s_.store_.append_attitude_frames(run_, step_, attempt_, attitude_);
    attitude_.clear();
  }

  /// Before the link is touched or the attempt closed: stop reading, book every frame read so far
  /// into the attempt and commit it. (An error that ended reading is dropped: the run is already
  /// on its way to a hold, for this or another reason.)
  void keep_what_was_read() {
    reader_.stop();
    for (const ReceivedFrame& r : reader_.drain()) take(r);
    if (attempt_open_) {
      const std::vector<wire::probe::AttitudeFrame> last = reader_.drain_attitude();
      attitude_.insert(attitude_.end(), last.begin(), last.end());
    }
    flush();
  }

  /// Feeds the watchdog, reads the stand and refuses to go on with a fault, an e-stop or an axis
  /// that lost its homing (a controller restart). Every poll is stamped with the host clock.
  void poll_stand() {
    last_poll_ = Clock::now();
    s_.stand_.kick_watchdog();
    Poll p;
    p.sent = host_now();
    p.state = s_.stand_.read_state();
    p.replied = host_now();
    cache_ = p.state;
    last_reply_ = p.replied;
    if (watching_) watched_.push_back(p);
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
                                                              std::to_string(ax.fault_code) + ", " +
                                                              wire::stand::fault_code_name(ax.fault_code) + ") on " +
                                                              s_.stand_.describe());
      if (homed_ && !ax.homed)
        throw TurntableError(TurntableError::Kind::Fault, "stand axis " + std::to_string(a) +
                                                              " is no longer homed (controller restart?) on " + s_.stand_.describe());
      if (!std::isfinite(ax.position))
        throw TurntableError(TurntableError::Kind::BadValue, "stand axis " + std::to_string(a) + " reports a non-finite position");
    }
  }

  /// Reads the chamber; an alarm holds the run (the air may be anywhere: the set point's soak is
  /// made again after the recovery).
  void poll_chamber() {
    last_chamber_poll_ = Clock::now();
    const ChamberState c = s_.chamber_->read_state();
    chamber_air_degc_ = c.air_degc;
    if (c.alarm) {
      std::ostringstream bits;
      bits << std::hex << c.alarm_bits;
      throw ChamberError(ChamberError::Kind::Alarm, "chamber alarm (bits 0x" + bits.str() + ") on " + s_.chamber_->describe() +
                                                        " at air " + format(c.air_degc, 1) +
                                                        " degC: make the chamber safe and clear its alarm, then continue");
    }
  }

  /// Stops the chamber's control at the end of a complete run (a failure is logged: the data is in).
  void stop_chamber() {
    if (!chamber_active_) return;
    try {
      s_.chamber_->stop();
      log("chamber stopped (" + s_.chamber_->describe() + ")");
    } catch (const ChamberError& e) {
      log(std::string("could not stop the chamber: ") + e.what(), LogLevel::Warning);
    }
    chamber_active_ = false;
  }

  /// Consumes frames until every axis in `targets` is at rest in position at its target; returns
  /// the host time of the reply that said so.
  double wait_in_position(const std::vector<std::pair<int, double>>& targets, const char* what) {
    poll_stand();
    const std::size_t limit = static_cast<std::size_t>(std::ceil(s_.options_.move_timeout_s / dt_));
    for (std::size_t k = 0;; ++k) {
      bool done = true;
      for (const auto& [axis, target] : targets) {
        const AxisState& a = cache_.axes.at(static_cast<std::size_t>(axis));
        done = done && !a.moving && a.in_position && std::abs(a.position - target) < 1e-3;
      }
      if (done) return last_reply_;
      if (k > limit)
        throw TurntableError(TurntableError::Kind::Fault, std::string(what) + " did not finish within " +
                                                              format(s_.options_.move_timeout_s, 0) + " s of probe time");
      pump();
    }
  }

  /// The first frame made wholly after `host_s` (a stand reply, an operator's answer) plus
  /// `after_s` of probe time: its period starts at least one period after the probe time the
  /// host's moment maps to (docs/sequencer.md §Time; the one period covers the link's least
  /// latency). Frames before it, however many queued, are read into the attempt and not used.
  /// The deadline counts only frames received after `host_s`: a backlog the reader took in
  /// before it (the sequencer behind the stream: a slow store commit, a loaded machine, a
  /// simulator at ×1000 where 6000 frames are 0.6 s) says nothing about the probe's clock.
  ReceivedFrame first_frame_after(double host_s, double after_s) {
    std::optional<double> boundary;
    const std::size_t limit = static_cast<std::size_t>(std::ceil((s_.options_.move_timeout_s + after_s) / dt_));
    for (std::size_t k = 0;;) {
      const ReceivedFrame r = pump();
      if (r.received > host_s) ++k;
      if (!boundary && clock_.covers(host_s))
        if (const std::optional<double> p = clock_.probe_time_at(host_s)) boundary = *p + dt_ + after_s;
      // Probe times are whole µs: a µs below the boundary is still after it.
      if (boundary && probe_seconds(r.frame) - dt_ >= *boundary - 1e-6) return r;
      if (k > limit)
        throw ProbeLinkError(ProbeLinkError::Kind::Protocol,
                             "probe " + s_.probe_.describe() + ": its clock cannot be followed (no frame dated after the stand's reply)");
    }
  }

  // ---- bring-up and recovery ---------------------------------------------------------------

  void bring_up() {
    enter(RunState::Connecting, s_.stand_.describe() + ", probe " + s_.probe_.describe());
    connect_stand();
    if (s_.stand_.axis_count() != 1 && s_.stand_.axis_count() != 3)
      throw TurntableError(TurntableError::Kind::Protocol, "stand reports " + std::to_string(s_.stand_.axis_count()) + " axes (1 or 3 expected)");
    if (plan_.station_count() > 0 && s_.stand_.axis_count() != 3)
      throw InputError("plan " + plan_.source + ": verification stations need a 3-axis stand; " + s_.stand_.describe() + " has " +
                       std::to_string(s_.stand_.axis_count()));
    measure_polling();
    connect_chamber();
    s_.probe_.open();
    const wire::probe::Identity id = s_.probe_.identify(s_.options_.command_timeout);
    const auto rate = static_cast<std::uint16_t>(std::lround(plan_.sample_rate));
    if (std::abs(plan_.sample_rate - rate) > 1e-9 || rate == 0)
      throw ProbeLinkError(ProbeLinkError::Kind::Refused, "plan " + plan_.source + ": sample_rate_hz " + format(plan_.sample_rate) +
                                                              " is not a whole number of Hz the probe can be set to");
    if (id.sample_rate_hz != rate) s_.probe_.set_rate(rate, s_.options_.command_timeout);
    start_reading();
    home_all();
  }

  /// A plan with temperatures: the chamber is there, every set point within its limits (checked
  /// before anything is written to it), connected and not in alarm.
  void connect_chamber() {
    if (plan_.temperatures.empty()) return;
    if (!s_.chamber_)
      throw InputError("plan " + plan_.source + ": temperature set points need a thermal chamber ([chamber] in the bench file)");
    const ChamberLimits& lim = s_.chamber_->limits();
    for (const calib::TemperatureStage& st : plan_.temperatures)
      if (st.set_point_degc < lim.min_set_point_degc || st.set_point_degc > lim.max_set_point_degc)
        throw InputError("plan " + plan_.source + ": set point " + format(st.set_point_degc, 1) + " degC is outside the chamber's limits " +
                         format(lim.min_set_point_degc, 1) + " ... " + format(lim.max_set_point_degc, 1) + " degC (" +
                         s_.chamber_->describe() + ")");
    s_.chamber_->connect();
    chamber_active_ = true;
    poll_chamber();
  }

  /// Tells the probe to stream and starts reading it (a fresh clock: it may have restarted).
  void start_reading() {
    s_.probe_.start_stream(s_.options_.command_timeout);
    clock_.reset();
    clock_frames_.reset();
    reader_.start();
  }

  /// How long one stand poll takes, against the poll period and the frame period: a bench whose
  /// polling cannot keep up is told so (the probe is read on its own thread whatever the stand
  /// does, but a stand state is then seen later, and its watchdog fed less often, than set).
  void measure_polling() {
    std::vector<double> times;
    for (int k = 0; k < 5; ++k) {
      const auto t0 = Clock::now();
      s_.stand_.kick_watchdog();
      (void)s_.stand_.read_state();
      times.push_back(std::chrono::duration<double>(Clock::now() - t0).count());
    }
    std::sort(times.begin(), times.end());
    const double poll = times[times.size() / 2];
    const double period = std::chrono::duration<double>(s_.options_.poll_period).count();
    std::string line = "stand poll takes " + format(poll * 1e3, 1) + " ms (median of 5; poll period " + format(period * 1e3, 0) +
                       " ms, probe frame period " + format(dt_ * 1e3, 0) + " ms)";
    if (poll > period && period > 0.0) {
      log(line + ": the stand is read every " + format(poll * 1e3, 0) + " ms, not every " + format(period * 1e3, 0) +
              " ms; its watchdog is fed that often (docs/turntable-driver.md §RTU timing)",
          LogLevel::Warning);
    } else if (poll > dt_) {
      log(line + ": a stand state is seen up to " + format(poll * 1e3, 0) +
              " ms late; steps start later by as much (docs/turntable-driver.md §RTU timing)",
          LogLevel::Warning);
    } else {
      log(line);
    }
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
      if (!ax.homed || home_again_) s_.stand_.home(a);
    }
    home_again_ = false;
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
  void recover(std::string problem) {
    soaking_ = false;
    s_.stand_.quick_stop_all();
    keep_what_was_read();
    attempt_open_ = false;
    watching_ = false;
    enter(RunState::Held, problem);
    for (;;) {
      if (!s_.operator_.request_recovery(problem)) throw OperatorStopped{};
      try {
        enter(RunState::Connecting, "reconnecting after: " + problem);
        s_.stand_.disconnect();
        connect_stand();
        soaked_ = -1;  // the block must be shown stable again at the set point
        if (chamber_active_ || !plan_.temperatures.empty()) {
          if (s_.chamber_) s_.chamber_->disconnect();
          connect_chamber();
        }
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
        start_reading();
        home_all();
        return;
      } catch (const DeviceError& e) {  // the stand, the probe's link or the chamber
        problem = e.what();  // the operator is asked about the latest reason, not the first
      }
      s_.stand_.quick_stop_all();
      keep_what_was_read();
      enter(RunState::Held, problem);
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
        else if (record.station) station_time_ += std::get<calib::StaticPoint>(record.summary).duration;
        else if (const auto* p = std::get_if<calib::StaticPoint>(&record.summary)) dwell_time_ += p->duration;
        else turn_time_ += std::get<calib::RateTurn>(record.summary).duration;
        log("step " + std::to_string(step + 1) + " complete (attempt " + std::to_string(attempt_ + 1) + ")");
        return true;
      } catch (const Reacquire& r) {
        flush();
        attempt_open_ = false;
        watching_ = false;
        log("step " + std::to_string(step + 1) + " attempt " + std::to_string(attempt_ + 1) + " not kept: " + r.why,
            LogLevel::Warning);
        if (++bad_data >= s_.options_.max_attempts) {
          recover("step " + std::to_string(step + 1) + ": " + std::to_string(bad_data) + " attempts not kept, the last: " + r.why);
          bad_data = 0;
        }
      } catch (const WiringFault& w) {
        flush();
        attempt_open_ = false;
        // Every axis homes again before the step is retried, so that its move (or turn) is made,
        // and checked, again: a "continue" without a fix must not let the step through.
        home_again_ = true;
        recover("step " + std::to_string(step + 1) + ", " + w.why +
                "; fix it, then continue (the step is acquired again; docs/sequencer.md §Wiring)");
      } catch (const DeviceError& e) {  // the stand, the probe's link or the chamber
        recover(e.what());
      }
    }
  }

  void open_attempt(std::size_t step) {
    attempt_ = s_.store_.attempts(run_, step);
    buffer_.clear();
    attitude_.clear();
    attempt_open_ = true;
    step_frames_ = 0;
    step_frames_wanted_ = 0;
  }

  StepRecord execute(std::size_t step) {
    open_attempt(step);
    // The first step at a set point (or after a recovery): soak first, its frames in this attempt.
    if (const int k = plan_.temperature_of(step); k >= 0 && k != soaked_) soak(static_cast<std::size_t>(k));
    if (const auto* st = std::get_if<calib::StaticStep>(&plan_.steps[step])) return static_point(step, *st);
    if (const auto* re = std::get_if<calib::RecordStep>(&plan_.steps[step])) return noise_record(step, *re);
    if (const auto* sn = std::get_if<calib::StationStep>(&plan_.steps[step])) return station(step, *sn);
    return rate_turn(step, std::get<calib::TurnStep>(plan_.steps[step]));
  }

  /// Moves to `up` (and `heading` if given) and checks the orientation from the accelerometers.
  /// Returns the host time from which the pose holds: the stand's reply that it is in position
  /// (or, with no move, that it is at rest there), or the operator's answer after a hand flip.
  double pose(model::UpAxis up, std::optional<double> heading) {
    position_ = model::to_string(up);
    heading_deg_ = heading ? std::optional<double>(to_deg(*heading)) : std::nullopt;
    std::vector<std::pair<int, double>> targets;
    poll_stand();
    double ready = last_reply_;
    if (s_.stand_.axis_count() == 3) {
      const model::StandPose p = model::stand_pose_for(up);
      if (std::abs(cache_.axes[1].position - p.inclination) > 1e-3) targets.emplace_back(1, p.inclination);
      const double here = cache_.axes[2].position, toolface = nearest_toolface(p.toolface);
      if (std::abs(here - toolface) > 1e-3) targets.emplace_back(2, toolface);
    }
    if (heading && std::abs(cache_.axes[0].position - *heading) > 1e-3) targets.emplace_back(0, *heading);
    if (!targets.empty()) {
      enter(RunState::Moving, position_ + (heading ? " at " + format(to_deg(*heading), 1) + " deg" : ""));
      const TurntableState before = cache_;
      for (const auto& [axis, target] : targets) s_.stand_.move_to(axis, target);
      ready = wait_in_position(targets, "the move");
      for (const auto& target : targets) check_encoder(target.first, before, cache_);
    }
    if (known_up_ != up) {
      if (s_.stand_.axis_count() == 1) {
        ready = flip_to(up, ready);
      } else {
        const std::string seen = check_orientation(up, ready, 0.0, false);
        if (!seen.empty())
          throw TurntableError(TurntableError::Kind::Fault, "the stand's pose for " + model::to_string(up) + " up has " + seen +
                                                                ": check the probe's mounting on the stand");
      }
      known_up_ = up;
    }
    // From here on every poll is kept: a point needs the stand still from `ready` to its end.
    reference_ = cache_;
    watched_.clear();
    watching_ = true;
    return ready;
  }

  /// Stand axis `axis`'s raw counts against its position over a move (docs/sequencer.md §Wiring).
  void check_encoder(int axis, const TurntableState& before, const TurntableState& after) const {
    if (after.counts_per_rev == 0) return;
    const auto a = static_cast<std::size_t>(axis);
    const double moved = after.axes.at(a).position - before.axes.at(a).position;
    // A move of 2^30 counts or more could have wrapped the 32-bit difference: not judged.
    if (std::abs(moved) / (2.0 * kPi) * static_cast<double>(after.counts_per_rev) >= 1073741824.0) return;
    const auto counts = static_cast<std::int32_t>(static_cast<std::uint32_t>(after.axes.at(a).encoder_counts) -
                                                  static_cast<std::uint32_t>(before.axes.at(a).encoder_counts));
    const double counted = 2.0 * kPi * static_cast<double>(counts) / static_cast<double>(after.counts_per_rev);
    if (const auto why = check_encoder_direction(axis, moved, counted))
      throw WiringFault{*why};
  }

  double nearest_toolface(double toolface) const { return model::nearest_toolface(cache_.axes[2].position, toolface); }

  /// A verification station's pose on a 3-axis stand: the three axes to the plan's angles, then
  /// the accelerometers against the gravity direction those angles give (§Orientation check): a
  /// probe that does not see it is mounted wrongly (a fault). Returns the host time of the
  /// stand's in-position reply.
  double station_pose(const calib::StationStep& st) {
    position_ = model::to_string(st.up);
    heading_deg_ = to_deg(st.azimuth);
    poll_stand();
    double ready = last_reply_;
    std::vector<std::pair<int, double>> targets;
    if (std::abs(cache_.axes[1].position - st.inclination) > 1e-3) targets.emplace_back(1, st.inclination);
    if (const double t = nearest_toolface(st.toolface); std::abs(cache_.axes[2].position - t) > 1e-3) targets.emplace_back(2, t);
    if (std::abs(cache_.axes[0].position - st.azimuth) > 1e-3) targets.emplace_back(0, st.azimuth);
    const std::string where = "inclination " + format(to_deg(st.inclination), 1) + ", azimuth " + format(to_deg(st.azimuth), 1) +
                              ", toolface " + format(to_deg(st.toolface), 1) + " deg";
    if (!targets.empty()) {
      enter(RunState::Moving, "station at " + where);
      for (const auto& [axis, target] : targets) s_.stand_.move_to(axis, target);
      ready = wait_in_position(targets, "the move");
    }
    // At rest f_b = g (sin i cos t, −sin i sin t, −cos i) (docs/conventions.md §Tool angles).
    const Eigen::Vector3d expected(std::sin(st.inclination) * std::cos(st.toolface),
                                   -std::sin(st.inclination) * std::sin(st.toolface), -std::cos(st.inclination));
    const Eigen::Vector3d seen = mean_accel_g(ready, 0.0, false);
    if ((seen - expected).cwiseAbs().maxCoeff() >= s_.options_.orientation_tolerance)
      throw TurntableError(TurntableError::Kind::Fault, "the stand's pose for the station at " + where + " has the accelerometers at (" +
                                                            format(seen[0]) + ", " + format(seen[1]) + ", " + format(seen[2]) +
                                                            ") g, not (" + format(expected[0]) + ", " + format(expected[1]) + ", " +
                                                            format(expected[2]) + ") g: check the probe's mounting on the stand");
    known_up_.reset();  // the next calibration pose is checked again
    reference_ = cache_;
    watched_.clear();
    watching_ = true;
    return ready;
  }

  /// Asks for the fixture to be flipped until the accelerometers agree; returns the host time of
  /// the operator's last answer.
  double flip_to(model::UpAxis up, double ready) {
    std::string seen = check_orientation(up, ready, 0.0, true);
    while (!seen.empty()) {
      const std::string instructions = position_name(up) + ": mount the fixture with the probe's " + model::to_string(up) +
                                       " axis up (the accelerometers now see " + seen + ")";
      enter(RunState::AwaitingOperator, instructions);
      ready = ask_flip(up, instructions);
      // Let the fixture come to rest for a second of probe time after the answer.
      seen = check_orientation(up, ready, 1.0, true);
      if (!seen.empty()) log("wrong flip: expected " + model::to_string(up) + " up, the accelerometers see " + seen, LogLevel::Warning);
    }
    return ready;
  }

  /// Asks for a flip; returns the host time of the answer. With `operator_thread`, the question
  /// waits on its own thread while this one goes on taking frames (into the attempt: nothing is
  /// lost) and feeding the stand's watchdog.
  double ask_flip(model::UpAxis up, const std::string& instructions) {
    const auto asked = Clock::now();
    bool yes = false;
    double answered = 0.0;
    if (!s_.options_.operator_thread) {
      yes = s_.operator_.request_flip(up, instructions);
      answered = host_now();
    } else {
      std::future<std::pair<bool, double>> answer = std::async(std::launch::async, [&] {
        const bool ok = s_.operator_.request_flip(up, instructions);
        return std::pair{ok, host_now()};
      });
      while (answer.wait_for(std::chrono::seconds(0)) != std::future_status::ready) pump();
      std::tie(yes, answered) = answer.get();
    }
    flip_wall_s_ += std::chrono::duration<double>(Clock::now() - asked).count();
    ++flips_;
    if (!yes) throw OperatorStopped{};
    return answered;
  }

  /// The accelerometers averaged over the first `check_frames` frames at rest made wholly after
  /// `ready_host` + `rest_s`, in g of the site with the nominal scale: a frame made before
  /// (queued, or during the move or the flip) never counts. On a table (`hand_flip`) frames that
  /// show the fixture still moving are skipped; on a 3-axis stand that said it is in position
  /// the probe must not turn.
  Eigen::Vector3d mean_accel_g(double ready_host, double rest_s, bool hand_flip) {
    FrameChecker checker(limits_);
    ReceivedFrame r = first_frame_after(ready_host, rest_s);
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    std::size_t n = 0;
    const std::size_t limit = static_cast<std::size_t>(std::ceil(s_.options_.move_timeout_s / dt_));
    for (std::size_t k = 0;; ++k) {
      if (const auto why = checker.check(r.frame)) throw Reacquire{*why};
      if (checker.turning(r.frame)) {
        // On a table the fixture may still be in the operator's hands: wait for rest. On a
        // 3-axis stand that said it is in position the probe must not turn.
        if (!hand_flip) throw Reacquire{"frame " + std::to_string(r.frame.sequence) + ": the gyros show the probe turning although the stand reports it in position"};
        sum.setZero();
        n = 0;
      } else {
        for (std::size_t i = 0; i < 3; ++i) sum[static_cast<Eigen::Index>(i)] += r.frame.accel[i];
        if (++n == s_.options_.check_frames) break;
      }
      if (k > limit) throw Reacquire{"the probe did not come to rest for the orientation check"};
      r = pump();
    }
    return sum.cwiseQuotient(s_.options_.probe_type.nominal().accel) / (static_cast<double>(n) * dt_ * site_.gravity());
  }

  /// Empty if the accelerometers agree `up` is up; otherwise what they see ("−Y up", "no axis up").
  std::string check_orientation(model::UpAxis up, double ready_host, double rest_s, bool hand_flip) {
    const Eigen::Vector3d f = mean_accel_g(ready_host, rest_s, hand_flip);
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

  calib::StandAngles angles(const TurntableState& s) const {
    calib::StandAngles a;
    a.azimuth = s.axes[0].position;
    if (s.axes.size() == 3) {
      a.inclination = s.axes[1].position;
      a.toolface = s.axes[2].position;
    }
    return a;
  }

  /// The stand's polls from the pose to now: none may show an axis moving or away from where it
  /// was when the pose was reached (the motion during the window, not only at its ends).
  void check_stand_still(const char* window) {
    watching_ = false;
    double creep = 0.0;
    for (const Poll& p : watched_) {
      for (std::size_t a = 0; a < p.state.axes.size() && a < reference_.axes.size(); ++a) {
        if (p.state.axes[a].moving)
          throw Reacquire{"the stand reported axis " + std::to_string(a) + " moving during the " + window};
        creep = std::max(creep, std::abs(p.state.axes[a].position - reference_.axes[a].position));
      }
    }
    if (creep > s_.options_.stand_still_tolerance)
      throw Reacquire{"the stand moved " + format(to_deg(creep) * 3600.0, 1) + " arcsec during the " + window};
  }

  /// CRC errors and lost frames of an acquisition window, from the link's counters before its
  /// first frame and after its last; CRC errors are named first (a corrupted frame is also a gap).
  void check_health(StepRecord& r, const wire::probe::DecoderStats& before) {
    r.crc_errors = (stats_.crc_errors - before.crc_errors) + (stats_.malformed - before.malformed);
    if (r.crc_errors > s_.options_.max_crc_errors_per_point)
      throw Reacquire{std::to_string(r.crc_errors) + " corrupted packets (CRC errors; limit " +
                      std::to_string(s_.options_.max_crc_errors_per_point) + ")" +
                      (r.frames_missing > 0 ? ", " + std::to_string(r.frames_missing) + " frames missing" : "")};
    if (r.frames_missing > 0)
      throw Reacquire{std::to_string(r.frames_missing) + " frames missing in the probe's sequence" +
                      (r.crc_errors > 0 ? " (" + std::to_string(r.crc_errors) + " corrupted packets)" : " (none corrupted on the link)")};
  }

  /// A window frame: believed, in sequence, counted.
  void track(StepRecord& r, FrameChecker& checker, const ReceivedFrame& f, std::size_t k) {
    if (const auto why = checker.check(f.frame)) throw Reacquire{*why};
    if (k == 0) r.first_sequence = f.frame.sequence;
    r.frames_missing += checker.missing();
    r.last_sequence = f.frame.sequence;
  }

  /// Commands the chamber to the stage's set point and reads frames until the probe's own block
  /// temperature has changed at less than the plan's rate for its stable time (docs/sequencer.md
  /// §Temperatures): the rate is the least-squares slope over the last `soak_rate_window_s` of
  /// probe time, and the stable time restarts whenever it exceeds the limit. Longer than the
  /// stage's timeout: ChamberError NotStable (the run is held).
  void soak(std::size_t k) {
    const calib::TemperatureStage& st = plan_.temperatures[k];
    const bool near = std::isfinite(st.within);  // a distance criterion too
    const std::string criterion = "the block's rate below " + format(st.stable_rate * 60.0, 3) + " degC/min" +
                                  (near ? " and within " + format(st.within, 3) + " degC of the set point" : std::string()) + " for " +
                                  format(st.stable_for / 60.0, 1) + " min";
    enter(RunState::Soaking, "set point " + format(st.set_point_degc, 1) + " degC (" + std::to_string(k + 1) + " of " +
                                 std::to_string(plan_.temperatures.size()) + "); " + criterion);
    const double from = std::isfinite(block_degc_) ? block_degc_ : st.set_point_degc;
    s_.chamber_->set_set_point(st.set_point_degc);
    s_.chamber_->run();
    poll_chamber();
    soaking_ = true;
    block_rate_ = std::nan("");
    step_frames_wanted_ = 0;
    const double window = std::min(s_.options_.soak_rate_window_s, st.stable_for);
    std::deque<std::pair<double, double>> recent;  // (probe time, block °C) of the last `window`
    std::optional<double> stable_since;
    ReceivedFrame f = pump();
    soak_start_ = probe_seconds(f.frame);
    for (;;) {
      const double t = probe_seconds(f.frame);
      recent.emplace_back(t, block_degc_);
      while (!recent.empty() && recent.front().first < t - window) recent.pop_front();
      if (recent.size() >= 3 && t - recent.front().first >= 0.9 * window) {
        block_rate_ = slope(recent);
        if (std::abs(block_rate_) < st.stable_rate && std::abs(block_degc_ - st.set_point_degc) <= st.within) {
          if (!stable_since) stable_since = t;
        } else {
          stable_since.reset();
        }
      }
      if (stable_since && t - *stable_since >= st.stable_for) break;
      if (t - soak_start_ > st.timeout)
        throw ChamberError(ChamberError::Kind::NotStable,
                           "the probe's block did not stabilise at set point " + format(st.set_point_degc, 1) + " degC within " +
                               format(st.timeout / 60.0, 1) + " min (" + criterion + "; the last rate " +
                               format(block_rate_ * 60.0, 3) + " degC/min, block " + format(block_degc_, 2) + " degC, air " +
                               format(chamber_air_degc_, 1) + " degC): check the chamber's control, then continue");
      f = pump();
    }
    soaking_ = false;
    soaked_ = static_cast<int>(k);
    const double took = probe_seconds(f.frame) - soak_start_;
    soak_time_ += took;
    const double ramp = s_.chamber_->limits().max_ramp_degc_per_min / 60.0;
    soak_estimated_ += (ramp > 0.0 ? std::abs(st.set_point_degc - from) / ramp : 0.0) + st.stable_for;
    log("soaked at " + format(st.set_point_degc, 1) + " degC in " + format(took / 60.0, 1) + " min of probe time (block " +
        format(block_degc_, 2) + " degC, rate " + format(block_rate_ * 60.0, 4) + " degC/min)");
  }

  /// Least-squares slope of (t, y) pairs.
  static double slope(const std::deque<std::pair<double, double>>& v) {
    const double t0 = v.front().first;
    double st = 0, sy = 0, stt = 0, sty = 0;
    for (const auto& [t, y] : v) {
      const double x = t - t0;
      st += x;
      sy += y;
      stt += x * x;
      sty += x * y;
    }
    const double n = static_cast<double>(v.size());
    const double d = n * stt - st * st;
    return d > 0.0 ? (n * sty - st * sy) / d : 0.0;
  }

  StepRecord static_point(std::size_t step, const calib::StaticStep& st) {
    const double ready = pose(st.up, st.heading);
    return dwell(step, ready, st.up, st.heading, st.settle, st.dwell_frames,
                 position_ + " at " + format(to_deg(st.heading), 1) + " deg, " + std::to_string(st.dwell_frames) + " frames");
  }

  /// A verification station: acquired like a static point at the station's pose (its frames, and
  /// the probe's attitude frames, are in the store), summarised, not an observation for the
  /// solvers. One frame more is read after the dwell, so that the probe's attitude frame for a
  /// window ending with the dwell's last frame (sent right after it) is in the attempt too.
  StepRecord station(std::size_t step, const calib::StationStep& st) {
    const double ready = station_pose(st);
    std::size_t n = 0;
    for (std::size_t i = 0; i <= step; ++i) n += std::holds_alternative<calib::StationStep>(plan_.steps[i]);
    StepRecord r = dwell(step, ready, st.up, st.azimuth, st.settle, st.dwell_frames,
                         "station " + std::to_string(n) + " of " + std::to_string(plan_.station_count()) + ", " +
                             std::to_string(st.dwell_frames) + " frames",
                         true);
    r.station = calib::StandAngles{st.azimuth, st.inclination, st.toolface};
    return r;
  }

  /// A plan's static record for the noise analysis: acquired like a static point (all its frames
  /// are in the store), summarised, but not an observation for the solvers.
  StepRecord noise_record(std::size_t step, const calib::RecordStep& re) {
    const double ready = pose(re.up, re.heading);
    StepRecord r = dwell(step, ready, re.up, re.heading, re.settle, re.frames,
                         position_ + " at " + format(to_deg(re.heading), 1) + " deg, " + std::to_string(re.frames) +
                             " frames (noise record '" + re.label + "')");
    r.noise_record = true;
    return r;
  }

  /// From the pose reached at host time `ready`: settle, then `frames` consecutive frames at rest.
  StepRecord dwell(std::size_t step, double ready, model::UpAxis up, double heading, double settle_s, std::size_t frames,
                   const std::string& what, bool one_more_frame = false) {
    enter(RunState::Settling, format(settle_s, 1) + " s");
    ReceivedFrame f = first_frame_after(ready, settle_s);
    const wire::probe::DecoderStats before = stats_before_;
    enter(RunState::Acquiring, what);
    StepRecord r;
    r.index = step;
    r.attempt = attempt_;
    calib::StaticPoint p;
    p.up = up;
    p.heading = heading;
    p.start_time = probe_seconds(f.frame) - dt_;
    calib::StaticAccumulator acc;
    FrameChecker checker(limits_);
    step_frames_wanted_ = frames;
    for (std::size_t k = 0; k < frames; ++k) {
      if (k > 0) f = pump();
      track(r, checker, f, k);
      if (checker.turning(f.frame))
        throw Reacquire{"frame " + std::to_string(f.frame.sequence) + ": the gyros show the probe turning during the dwell"};
      acc.add(dt_, Eigen::Vector3d(f.frame.gyro[0], f.frame.gyro[1], f.frame.gyro[2]),
              Eigen::Vector3d(f.frame.accel[0], f.frame.accel[1], f.frame.accel[2]), f.frame.gyro_temperature_degc());
      step_frames_ = k + 1;
    }
    poll_stand();
    check_stand_still("settle and dwell");
    check_health(r, before);
    if (one_more_frame) pump();
    acc.finish(p);
    const calib::StandAngles start = angles(reference_), end = angles(cache_);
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
    const double ready = pose(t.up, first != turn_start_.end() ? std::optional<double>(first->second) : std::nullopt);
    if (first == turn_start_.end()) turn_start_[step] = cache_.axes[0].position;
    enter(RunState::Settling, format(t.settle, 1) + " s");
    ReceivedFrame f = first_frame_after(ready, t.settle);
    const wire::probe::DecoderStats before = stats_before_;
    check_stand_still("settle before the turn");
    enter(RunState::Turning, position_ + " up, " + format(to_deg(t.angle), 0) + " deg");
    const calib::StandAngles start = angles(cache_);
    const std::int32_t start_counts = cache_.axes[0].encoder_counts;
    const double target = start.azimuth + t.angle;
    const auto motion_frames = static_cast<std::size_t>(std::ceil(profile_duration(t.angle, t.rate, t.accel) / dt_));
    const auto slack = static_cast<std::size_t>(std::ceil(s_.options_.turn_slack_s / dt_));
    const std::size_t window = motion_frames + 2 * t.margin_frames + 1 + slack;
    const std::size_t limit = static_cast<std::size_t>(std::ceil(s_.options_.move_timeout_s / dt_));

    StepRecord r;
    r.index = step;
    r.attempt = attempt_;
    calib::RateTurn turn;
    turn.up = t.up;
    turn.encoder = start;
    turn.peak_rate = t.rate;
    turn.accel = t.accel;
    turn.start_time = probe_seconds(f.frame) - dt_;
    FrameChecker checker(limits_);
    std::array<std::int64_t, 3> gyro{}, accel{};
    double temperature_sum = 0.0;  // °C, the gyro block's channel (as a static point's)
    std::optional<double> commanded;  // host time the move was sent
    std::optional<double> stopped;    // host time of the reply that saw the table at rest at the target
    std::optional<std::size_t> at_rest_from;  // first frame made wholly after `stopped`
    std::optional<double> rest_boundary;
    step_frames_wanted_ = window;
    std::size_t k = 0;
    for (;; ++k) {
      if (k > 0) f = pump();
      track(r, checker, f, k);
      for (std::size_t i = 0; i < 3; ++i) {
        gyro[i] += f.frame.gyro[i];
        accel[i] += f.frame.accel[i];
      }
      temperature_sum += f.frame.gyro_temperature_degc();
      step_frames_ = k + 1;
      if (!commanded && checker.turning(f.frame))
        throw Reacquire{"frame " + std::to_string(f.frame.sequence) + ": the probe turned before the turn was commanded"};
      if (k + 1 == t.margin_frames || (t.margin_frames == 0 && k == 0)) {
        // The margin before the motion is in the window: command the move now.
        commanded = host_now();
        s_.stand_.move_to(0, target, t.rate, t.accel);
        poll_stand();
      }
      if (commanded && !stopped) {
        const AxisState& az = cache_.axes[0];
        if (last_reply_ > *commanded && !az.moving && az.in_position && std::abs(az.position - target) < 1e-3) stopped = last_reply_;
      }
      if (stopped && !rest_boundary && clock_.covers(*stopped))
        if (const std::optional<double> p = clock_.probe_time_at(*stopped)) rest_boundary = *p + dt_;
      if (rest_boundary && !at_rest_from && probe_seconds(f.frame) - dt_ >= *rest_boundary - 1e-6) at_rest_from = k;
      if (at_rest_from && k >= *at_rest_from && checker.turning(f.frame))
        throw Reacquire{"frame " + std::to_string(f.frame.sequence) + ": the probe still turned after the stand reported the turn done"};
      if (at_rest_from && k + 1 >= window && k + 1 >= *at_rest_from + t.margin_frames) {
        // The clock's estimate may have moved since the stop was dated (a reader that had fallen
        // behind, §Probe clock): dated again now, a later stop extends the window.
        if (const std::optional<double> p = clock_.probe_time_at(*stopped); p && *p + dt_ > *rest_boundary + 0.5 * dt_) {
          rest_boundary = *p + dt_;
          // The first frame wholly after it, one frame period apart from this one.
          at_rest_from = k + 1 + static_cast<std::size_t>(std::ceil(std::max(0.0, *rest_boundary - probe_seconds(f.frame)) / dt_));
          continue;
        }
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
    turn.temperature = temperature_sum / static_cast<double>(turn.samples);
    // When the motion began, on the probe's clock: the command's host time mapped (the stand
    // starts on receipt; a few ms on a serial line, which a full turn's integral does not see).
    const std::optional<double> command_probe = clock_.probe_time_at(*commanded);
    turn.motion_start = std::max(0.0, command_probe ? *command_probe - turn.start_time : static_cast<double>(t.margin_frames) * dt_);
    // Nothing is kept that the fit must refuse: the planned motion, from its start as the clock
    // dates it now, within the window.
    const double motion_end = turn.motion_start + profile_duration(t.angle, t.rate, t.accel);
    if (motion_end > turn.duration)
      throw Reacquire{"the turn's motion (" + format(motion_end, 2) + " s from the window's start, on the probe clock's latest "
                      "estimate) outlasts its window (" + format(turn.duration, 2) + " s)"};
    turn.angle = cache_.axes[0].position - start.azimuth;
    TurntableState at_start = cache_;
    at_start.axes[0].position = start.azimuth;
    at_start.axes[0].encoder_counts = start_counts;
    check_encoder(0, at_start, cache_);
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
    check_turn_signs(turn);
    return r;
  }

  /// The turn's gyros against the stand's angle and, with the static points of the same position
  /// acquired before it, the earth rate's sense (docs/sequencer.md §Wiring).
  void check_turn_signs(const calib::RateTurn& turn) {
    std::vector<calib::StaticPoint> same_position;
    for (const StepRecord& done : s_.store_.steps(run_))
      if (const auto* p = std::get_if<calib::StaticPoint>(&done.summary); p && p->up == turn.up && !done.station)
        same_position.push_back(*p);
    if (const auto why = check_turn_wiring(turn, s_.options_.probe_type, same_position, s_.options_.turn_scale_tolerance))
      throw WiringFault{*why};
  }

  Sequencer& s_;
  const calib::Plan& plan_;
  std::int64_t run_;
  model::Site site_;
  double dt_;
  Clock::time_point start_;
  FrameLimits limits_;
  ProbeReader reader_;
  ProbeClock clock_;
  FrameChecker clock_frames_{limits_};  // the frames that may date the clock
  wire::probe::DecoderStats stats_, stats_before_;  // after the last frame taken, and the one before
  Clock::time_point last_poll_{};
  double last_reply_ = 0.0;     // host time of the last stand reply
  TurntableState cache_;        // the last stand reply
  TurntableState reference_;    // the stand when the current pose was reached
  bool watching_ = false;       // keep every poll in watched_ (from the pose to the end of a window)
  std::vector<Poll> watched_;
  bool homed_ = false;
  bool home_again_ = false;     // home every axis at the next recovery, homed or not (after a wiring fault)
  std::optional<model::UpAxis> known_up_;
  std::vector<model::UpAxis> positions_;
  std::size_t step_ = 0, step_count_ = 0;
  int attempt_ = 0;
  bool attempt_open_ = false;
  std::vector<DataFrame> buffer_;
  std::vector<wire::probe::AttitudeFrame> attitude_;  // the probe's attitude frames of the open attempt
  std::size_t frames_seen_ = 0, step_frames_ = 0, step_frames_wanted_ = 0;
  std::string position_;
  std::optional<double> heading_deg_;
  double dwell_time_ = 0.0, turn_time_ = 0.0, record_time_ = 0.0, station_time_ = 0.0;  // probe time of the kept acquisitions
  double flip_wall_s_ = 0.0;    // wall time spent waiting for the operator's flips
  std::size_t flips_ = 0;
  std::map<std::size_t, double> turn_start_;  // azimuth at the start of each turn's first attempt
  // The chamber (a plan with temperatures).
  bool chamber_active_ = false;  // connected for this plan: read every chamber_poll_period
  Clock::time_point last_chamber_poll_{};
  int soaked_ = -1;              // the stage whose soak is done (since the last recovery)
  bool soaking_ = false;
  double soak_start_ = 0.0;      // probe time the soak under way began
  double soak_time_ = 0.0;       // probe time of the soaks done
  double soak_estimated_ = 0.0;  // their estimate (ramp + stable time), for the ETA
  double last_probe_s_ = 0.0;
  double block_degc_ = std::nan(""), block_rate_ = std::nan(""), chamber_air_degc_ = std::nan("");
};

Sequencer::Sequencer(Turntable& stand, ProbeLink& probe, RunStore& store, Operator& op, SequencerOptions options,
                     ProgressSink progress, LogSink log)
    : stand_(stand), probe_(probe), store_(store), operator_(op), options_(std::move(options)), progress_(std::move(progress)),
      log_(std::move(log)) {}

RunState Sequencer::run(const calib::Plan& plan, std::int64_t run, const model::Site& site) {
  if (!(plan.sample_rate > 0.0)) throw std::invalid_argument("plan " + plan.source + ": no sample rate");
  Impl impl(*this, plan, run, site);
  return impl.run();
}

}  // namespace fogcal::bench
