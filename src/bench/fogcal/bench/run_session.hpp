#pragma once
// A run put together (docs/sequencer.md §Starting and resuming): what `fogcal run` checks before
// it writes or connects anything, the store's lock, the choice of the run to resume and the
// checks that it can be resumed here, the connection of the stand and the probe, and the run's
// log. The command line only parses options and prints; the sequencer executes the plan.

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>

#include "fogcal/bench/bench_file.hpp"
#include "fogcal/bench/probe_link.hpp"
#include "fogcal/bench/run_store.hpp"
#include "fogcal/bench/sequencer.hpp"
#include "fogcal/bench/turntable.hpp"
#include "fogcal/calib/plan.hpp"

namespace fogcal::bench {

/// The store's lock, `STORE.lock`: an open-file-description write lock on the whole file, so one
/// `fogcal run` per store at a time (two would drive the same stand into the same runs). Released
/// when the RunLock goes or the process ends, however it ends. The file holds the id of the run
/// being executed, for `fogcal runs`.
class RunLock {
 public:
  /// Takes the lock. Throws StoreError "STORE: in use by another fogcal run (lock STORE.lock)".
  explicit RunLock(const std::string& store_path);
  ~RunLock();
  RunLock(const RunLock&) = delete;
  RunLock& operator=(const RunLock&) = delete;
  /// Writes the id of the run being executed into the lock file.
  void set_run(std::int64_t run);

  /// Whether a `fogcal run` holds the lock of the store at `store_path` (taking nothing), and
  /// which run it executes: nullopt when nobody holds it; 0 when the run is not known yet.
  static std::optional<std::int64_t> holder(const std::string& store_path);

 private:
  std::string path_;
  int fd_ = -1;
};

/// A run whose status says running but which no `fogcal run` executes: it was killed (or lost
/// power) while running. It is resumable like a held run. `lock_holder`: RunLock::holder.
bool is_interrupted(const RunHeader& run, std::optional<std::int64_t> lock_holder);
/// The status as `fogcal runs` shows it: the stored one, or "interrupted".
std::string shown_status(const RunHeader& run, std::optional<std::int64_t> lock_holder);

/// What `fogcal run` was asked to do.
struct RunRequest {
  std::string bench_path, plan_path, store_path;
  std::string turntable_uri, probe_uri;  // empty: the resumed run's links, else the bench file's
  std::string chamber_uri;               // empty: the bench file's [chamber] (a plan with temperatures)
  bool resume = false;
  std::optional<std::int64_t> run;       // with resume: the run to continue (default the latest unfinished)
  std::string operator_kind = "console";  // console | auto
  std::string sim_control;               // fogcal-sim's control port, for --operator auto
  /// The fogcal subcommand and its own options, for the resume line (`fogcal verify` runs its
  /// stations through the same session: "verify", "--coefficients FILE").
  std::string command = "run", command_options;
  /// Called once the stand and the probe answered and before anything is written to the store;
  /// throws InputError to refuse (fogcal verify checks the plan, the stand and the probe here).
  std::function<void(const BenchFile&, const calib::Plan&, const wire::probe::Identity&, const Turntable&)> check;
};

/// Everything checked before anything is written or connected.
struct PreparedRun {
  RunRequest request;
  BenchFile bench;               // turntable.uri and probe.uri: the links that will be used
  std::string bench_text;        // the bench file as read
  calib::Plan plan;              // the new run's plan, or the resumed run's own
  std::string plan_text;
  std::optional<RunHeader> resumed;
  std::string links_from;        // where the links came from, for messages
};

/// Checks the request: the bench file (its URIs are checked when it is read), the plan and its
/// size, the URIs given, the operator (`--operator auto` on a single-axis table needs
/// `--sim-control`; a console operator there needs a standard input that can answer, `console_fd`),
/// the store (an existing file must be a fogcal run store; a new one's directory must be
/// writable), and for a resume the run: not complete, its plan (and `--plan` if given, by hash),
/// its site and stand axes against the bench file; its links are reused unless given. Writes
/// nothing and connects nothing. Throws InputError or StoreError (bad input: `fogcal` exits 2).
PreparedRun prepare_run(const RunRequest& request, int console_fd);

/// The stand or the probe cannot be reached (`fogcal run` exits 3: nothing is lost, try again).
class BenchUnreachable : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class RunSession {
 public:
  /// One line of the run's log; `warning` for what went wrong.
  using LogSink = std::function<void(const std::string& line, bool warning)>;

  /// Takes the store's lock (StoreError if another fogcal run holds it) and, for a resume, opens
  /// the store and checks the run again under the lock. A new store is created only once the
  /// stand and the probe have answered.
  RunSession(PreparedRun prepared, LogSink log);
  ~RunSession();

  /// Connects the stand and the probe and checks they are the ones the run needs, then begins
  /// the new run (recording the probe's identity) or marks the resumed run running. Throws
  /// InputError when the stand is not the one the bench file describes or the probe is not the
  /// resumed run's (nothing written to the store), BenchUnreachable when either cannot be reached
  /// (the line names the link). Either line goes to the log, and to a resumed run's events.
  void connect(Turntable& stand, ProbeLink& probe);

  /// One line for the run's log: the log sink (console and STORE.log) and, once the run is
  /// known, the store's events. For the sequencer's companions: the stand driver's link events.
  void record(const std::string& line, bool warning = false);

  const PreparedRun& prepared() const { return p_; }
  const calib::Plan& plan() const { return p_.plan; }
  const BenchFile& bench() const { return p_.bench; }
  RunStore& store() { return *store_; }
  std::int64_t run_id() const { return run_; }

  /// How the run ended, for the closing line: Complete says what to do with the data (solve the
  /// points, analyse the noise records with fogcal allan); Held and Aborted how to resume.
  std::string closing_line(RunState end) const;
  /// The run stopped by an error outside the sequencer's handling: the run is held, the reason
  /// recorded; returns the closing line.
  std::string stopped(const std::string& why);
  /// `fogcal run --bench B --store S --resume --run N` (the request's command and its options):
  /// works as printed (the links are the run's).
  std::string resume_command() const;

 private:
  void connect_and_begin(Turntable& stand, ProbeLink& probe);
  [[noreturn]] void unreachable(const char* what, const std::string& uri, const std::string& why);

  PreparedRun p_;
  LogSink log_;
  RunLock lock_;
  std::unique_ptr<RunStore> store_;
  std::int64_t run_ = 0;
};

}  // namespace fogcal::bench
