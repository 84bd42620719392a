#pragma once
// The sequencer: executes a plan on a stand and a probe, step by step, committing each step to
// the run store before it advances (docs/sequencer.md). An explicit state machine; every
// transition is logged to the store's event log and to the log sink.

#include <atomic>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>

#include "fogcal/bench/probe_link.hpp"
#include "fogcal/bench/probe_reader.hpp"
#include "fogcal/bench/run_store.hpp"
#include "fogcal/bench/thermal_chamber.hpp"
#include "fogcal/bench/turntable.hpp"
#include "fogcal/calib/plan.hpp"
#include "fogcal/model/probe_type.hpp"
#include "fogcal/model/positions.hpp"
#include "fogcal/model/sensor_model.hpp"
#include "fogcal/model/units.hpp"

namespace fogcal::bench {

enum class RunState {
  Idle, Connecting, Homing, Soaking, Moving, Settling, Acquiring, Turning, AwaitingOperator, Held, Faulted,
  Aborted, Complete,
};
const char* to_string(RunState state);

/// The person at the bench (or a script standing in for them).
class Operator {
 public:
  virtual ~Operator() = default;
  /// Mount the fixture with `up` up (single-axis table). Returns once done; false stops the run
  /// (held, resumable). Called on its own thread unless SequencerOptions::operator_thread is off.
  virtual bool request_flip(model::UpAxis up, const std::string& instructions) = 0;
  /// The run is held for `problem`: true to try again now, false to stop (the run stays resumable).
  virtual bool request_recovery(const std::string& problem) = 0;
};

struct Progress {
  RunState state = RunState::Idle;
  std::size_t step = 0;          // 0-based index of the step under way
  std::size_t step_count = 0;
  std::string position;          // "+X" …
  std::optional<double> heading_deg;
  double table_angle_deg = 0.0;  // azimuth encoder
  std::size_t frames = 0;        // frames acquired for the step so far
  std::size_t frames_wanted = 0;
  double elapsed_s = 0.0;        // wall time since the sequencer started
  /// Wall time left: the probe time still to run (with the soaks still to come) at the
  /// wall/probe ratio seen so far, plus the hand flips still to come at the operator's mean time
  /// per flip so far (30 s before the first).
  double eta_s = 0.0;
  /// A plan with temperatures: the set point of the step under way, the probe's block temperature
  /// (its two channels' mean, the last frame) and, while soaking, its rate (°C/min, NaN until known).
  std::optional<double> set_point_degc;
  double block_degc = 0.0;
  double block_rate_degc_per_min = 0.0;
};

enum class LogLevel { Info, Warning };

struct SequencerOptions {
  std::chrono::milliseconds command_timeout{3000};  // probe command replies
  std::chrono::milliseconds probe_timeout{3000};    // no frame for this long: the probe stalled
  std::chrono::milliseconds poll_period{100};       // stand polled and its watchdog fed this often
  double move_timeout_s = 600.0;         // probe time a move may take before the stand is faulted
  double home_timeout_s = 600.0;
  int max_attempts = 3;                  // acquisitions of one step before the run is held
  std::uint64_t max_crc_errors_per_point = 0;  // more than this many and the point is re-acquired
  std::size_t check_frames = 10;         // frames averaged for the orientation check
  double orientation_tolerance = 0.05;   // fraction of g, for the up axis and the other two
  double turn_slack_s = 2.0;             // turn window beyond the planned profile and margins, s
  double stand_still_tolerance = 1e-4;   // rad an axis may creep during a static dwell
  /// Counts beyond these are physically impossible for the probe type (with its nominal scales):
  /// the frame is not believed and its acquisition is made again.
  double gyro_limit = 1000.0 * units::kDeg;                 // rad/s
  double accel_limit = 50.0 * units::kStandardGravity;      // m/s²
  /// Gyro rate (nominal scale, any axis) above which a frame is not at rest.
  double rest_rate = 0.5 * units::kDeg;                     // rad/s
  /// The probe type: every frame is mapped to the probe frame with it (bench::to_probe_frame),
  /// and the frame limits, the orientation check and the wiring checks convert counts with its
  /// nominal scales along the probe axes.
  model::ProbeType probe_type;
  /// A turn whose up-axis gyro (nominal scale) sees the stand's angle off by more than this
  /// fraction holds the run (docs/sequencer.md §Wiring); a reversed sign always does.
  double turn_scale_tolerance = 0.1;
  std::size_t flush_frames = 100;        // raw frames are committed at least this often
  /// Set (e.g. from a SIGINT handler) to stop at the next frame: the frames so far are committed,
  /// the stand quick-stopped, the run held (resumable).
  const std::atomic<bool>* stop_request = nullptr;
  /// Ask for flips on a thread of their own while frames keep being read and the watchdog fed.
  /// Off only for in-process test doubles whose world is not thread-safe.
  bool operator_thread = true;
  /// Read the probe on a thread of its own (docs/sequencer.md §Time), so that nothing waited for
  /// on this thread (a stand reply, a slow line) delays reading it. Off only for in-process test
  /// doubles whose world advances as frames are read.
  bool reader_thread = true;
  /// The host clock that stamps frames and stand replies (a test double's world time in-process).
  HostClock clock = steady_host_clock();
  /// A plan with temperatures: the chamber is read (its alarm holds the run) this often, wall time.
  std::chrono::milliseconds chamber_poll_period{1000};
  /// The probe time over which the block's rate is fitted (a least-squares slope) in a soak.
  double soak_rate_window_s = 60.0;
};

class Sequencer {
 public:
  using ProgressSink = std::function<void(const Progress&)>;
  using LogSink = std::function<void(LogLevel, const std::string&)>;

  Sequencer(Turntable& stand, ProbeLink& probe, RunStore& store, Operator& op, SequencerOptions options,
            ProgressSink progress = {}, LogSink log = {});

  /// Executes `plan` into `run` from its first incomplete step; a step half acquired when the
  /// run stopped is acquired again. Returns Complete, Held (stopped, resumable) or Aborted.
  /// The store's run status follows ("complete", "held", "aborted").
  RunState run(const calib::Plan& plan, std::int64_t run, const model::Site& site);

  RunState state() const { return state_; }
  /// The chamber a plan with temperature set points needs (docs/sequencer.md §Temperatures).
  void set_chamber(ThermalChamber* chamber) { chamber_ = chamber; }

 private:
  class Impl;
  Turntable& stand_;
  ThermalChamber* chamber_ = nullptr;
  ProbeLink& probe_;
  RunStore& store_;
  Operator& operator_;
  SequencerOptions options_;
  ProgressSink progress_;
  LogSink log_;
  RunState state_ = RunState::Idle;
  friend class Impl;
};

}  // namespace fogcal::bench
