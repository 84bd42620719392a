// fogcal run: execute a plan on a stand and a probe, into a run store (docs/sequencer.md).
#include "run_command.hpp"

#include <spdlog/sinks/basic_file_sink.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>
#include <fcntl.h>
#include <signal.h>
#include <sys/file.h>
#include <unistd.h>

#include <atomic>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <iostream>
#include <sstream>

#include "fogcal/bench/bench_file.hpp"
#include "fogcal/bench/modbus_turntable.hpp"
#include "fogcal/bench/operators.hpp"
#include "fogcal/bench/plan_file.hpp"
#include "fogcal/bench/probe_link.hpp"
#include "fogcal/bench/run_store.hpp"
#include "fogcal/bench/sequencer.hpp"
#include "fogcal/bench/sha256.hpp"

namespace fogcal::cli {

namespace {

/// Set by SIGINT/SIGTERM: the sequencer stops at the next frame, commits what it has, stops the
/// stand and leaves the run resumable.
std::atomic<bool> g_stop{false};
extern "C" void request_stop(int) { g_stop.store(true); }

std::string read_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw bench::InputError(path + ": cannot read");
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

/// One line refreshed in place on a terminal; plain lines at most every 10 s otherwise.
class ProgressDisplay {
 public:
  explicit ProgressDisplay(std::shared_ptr<spdlog::logger> log) : log_(std::move(log)), tty_(::isatty(STDERR_FILENO) == 1) {}
  ~ProgressDisplay() { clear(); }

  void operator()(const bench::Progress& p) {
    const auto now = std::chrono::steady_clock::now();
    const auto period = tty_ ? std::chrono::milliseconds(200) : std::chrono::milliseconds(10000);
    // On a terminal the line follows every change of state; in a log, one line every 10 s (the
    // transitions are logged anyway).
    if (now - last_ < period && (!tty_ || p.state == last_state_)) return;
    last_ = now;
    last_state_ = p.state;
    char line[256];
    std::snprintf(line, sizeof line, "step %zu/%zu  %-10s %-3s %s table %8.3f deg  frames %zu/%zu  elapsed %s  ETA %s",
                  p.step + 1, p.step_count, bench::to_string(p.state), p.position.c_str(),
                  p.heading_deg ? ("heading " + fixed(*p.heading_deg, 0) + " deg").c_str() : "", p.table_angle_deg, p.frames,
                  p.frames_wanted, clock(p.elapsed_s).c_str(), clock(p.eta_s).c_str());
    if (tty_) {
      std::fprintf(stderr, "\r\033[K%s", line);
      std::fflush(stderr);
      shown_ = true;
    } else {
      log_->info("{}", line);
    }
  }
  /// Before a log line on a terminal: take the progress line away.
  void clear() {
    if (tty_ && shown_) {
      std::fprintf(stderr, "\r\033[K");
      std::fflush(stderr);
      shown_ = false;
    }
  }

 private:
  static std::string fixed(double v, int digits) {
    char b[32];
    std::snprintf(b, sizeof b, "%.*f", digits, v);
    return b;
  }
  static std::string clock(double s) {
    const long t = std::lround(std::max(0.0, s));
    char b[32];
    std::snprintf(b, sizeof b, "%ld:%02ld:%02ld", t / 3600, (t / 60) % 60, t % 60);
    return b;
  }
  std::shared_ptr<spdlog::logger> log_;
  bool tty_;
  bool shown_ = false;
  std::chrono::steady_clock::time_point last_{};
  bench::RunState last_state_ = bench::RunState::Idle;
};

std::shared_ptr<spdlog::logger> make_logger(const std::string& store_path) {
  auto console = std::make_shared<spdlog::sinks::stderr_color_sink_mt>();
  auto file = std::make_shared<spdlog::sinks::basic_file_sink_mt>(store_path + ".log", /*truncate=*/false);
  console->set_pattern("%H:%M:%S %^%l%$ %v");
  file->set_pattern("%Y-%m-%dT%H:%M:%S.%e%z %l %v");
  auto log = std::make_shared<spdlog::logger>("fogcal", spdlog::sinks_init_list{console, file});
  log->flush_on(spdlog::level::info);
  return log;
}

}  // namespace

RunOutcome execute_run(const RunOptions& o) {
  bench::BenchFile bench_file = bench::load_bench(o.bench_path);
  const std::string bench_text = read_text(o.bench_path);
  if (!o.turntable_uri.empty()) bench_file.turntable.uri = o.turntable_uri;
  if (!o.probe_uri.empty()) bench_file.probe.uri = o.probe_uri;

  // One `fogcal run` per store at a time: two would drive the same stand into the same runs.
  const int lock = ::open((o.store_path + ".lock").c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (lock < 0) throw bench::InputError(o.store_path + ".lock: cannot create the lock file");
  if (::flock(lock, LOCK_EX | LOCK_NB) != 0) {
    ::close(lock);
    throw bench::InputError(o.store_path + ": in use by another fogcal run (lock " + o.store_path + ".lock)");
  }
  const std::unique_ptr<bench::RunStore> store = bench::RunStore::open(o.store_path);

  // The run: a new one, or the one to resume (whose own plan is used, so a resume can never mix
  // two plans).
  std::int64_t id = 0;
  calib::Plan plan;
  std::string plan_text;
  std::optional<bench::RunHeader> resumed;
  if (o.resume) {
    if (o.run_id > 0) {
      resumed = store->run(o.run_id);
    } else {
      for (const bench::RunHeader& h : store->runs())
        if (h.status != "complete") resumed = h;
      if (!resumed) throw bench::InputError(o.store_path + ": no unfinished run to resume");
    }
    if (resumed->status == "complete") throw bench::InputError(o.store_path + ": run " + std::to_string(resumed->id) + " is already complete");
    id = resumed->id;
    plan_text = resumed->plan_text;
    plan = bench::parse_plan(plan_text, o.store_path + " (plan of run " + std::to_string(id) + ")");
    if (!o.plan_path.empty() && bench::sha256_hex(read_text(o.plan_path)) != resumed->plan_hash)
      throw bench::InputError(o.plan_path + ": differs from the plan run " + std::to_string(id) + " was started with (" +
                              resumed->plan_name + "); resume without --plan or with the same file");
  } else {
    if (o.plan_path.empty()) throw bench::InputError("fogcal run: --plan FILE is required (or --resume)");
    plan_text = read_text(o.plan_path);
    plan = bench::parse_plan(plan_text, o.plan_path);
  }
  if (std::abs(plan.sample_rate - bench_file.probe.sample_rate_hz) > 1e-9)
    throw bench::InputError(plan.source + ": sample_rate_hz " + std::to_string(plan.sample_rate) + " but " + o.bench_path +
                            " sets the probe to " + std::to_string(bench_file.probe.sample_rate_hz) + " Hz");

  bench::ModbusTurntable stand(bench_file.turntable);
  const std::unique_ptr<bench::ProbeLink> probe = bench::make_probe_link(bench_file.probe.uri);
  const auto log = make_logger(o.store_path);

  // The stand must be the one the bench file describes, and which probe is on the bench is
  // recorded in a new run (checked on a resume): both before anything is written.
  try {
    stand.connect();
  } catch (const bench::TurntableError& e) {
    if (e.kind() == bench::TurntableError::Kind::Protocol) throw bench::InputError(o.bench_path + ": " + e.what());
    if (e.kind() != bench::TurntableError::Kind::NotHomed) throw;
  }
  probe->open();
  const wire::probe::Identity identity = probe->identify(bench_file.probe.command_timeout);
  if (resumed && resumed->stand_axes != stand.axis_count())
    throw bench::InputError(o.store_path + ": run " + std::to_string(id) + " was on a " + std::to_string(resumed->stand_axes) +
                            "-axis stand, " + stand.describe() + " has " + std::to_string(stand.axis_count()));
  if (resumed && (std::abs(resumed->site.latitude - bench_file.site.latitude) > 1e-9 ||
                  std::abs(resumed->site.height - bench_file.site.height) > 1e-3 ||
                  resumed->site.gravity() != bench_file.site.gravity()))
    throw bench::InputError(o.store_path + ": run " + std::to_string(id) + " was at another site than " + o.bench_path +
                            " describes (latitude, height or gravity differ)");
  if (resumed && resumed->probe_serial != identity.serial_number)
    throw bench::InputError(o.store_path + ": run " + std::to_string(id) + " was of probe " + resumed->probe_serial +
                            ", the probe on " + probe->describe() + " is " + identity.serial_number);
  if (o.check) o.check(bench_file, plan, identity, stand);
  if (!resumed) {
    bench::RunHeader h;
    h.software_version = FOGCAL_VERSION;
    h.probe_serial = identity.serial_number;
    h.probe_firmware = identity.firmware;
    h.plan_name = plan.name;
    h.plan_text = plan_text;
    h.plan_hash = bench::sha256_hex(plan_text);
    h.bench_text = bench_text;
    h.turntable = stand.describe();
    h.probe_link = probe->describe();
    h.site = bench_file.site;
    h.sample_rate = plan.sample_rate;
    h.step_count = plan.steps.size();
    h.stand_axes = stand.axis_count();
    id = store->begin_run(h);
  }
  log->info("run {} in {}: plan '{}' ({} steps), probe {} ({}), stand {}", id, o.store_path, plan.name, plan.steps.size(),
            identity.serial_number, probe->describe(), stand.describe());

  std::unique_ptr<bench::Operator> op;
  if (o.operator_kind == "auto")
    op = std::make_unique<bench::SimulatorOperator>(o.sim_control, 3, std::chrono::milliseconds(1000),
                                                    std::chrono::milliseconds(300));
  else
    op = std::make_unique<bench::ConsoleOperator>(std::cin, std::cerr, STDIN_FILENO, &g_stop);

  bench::SequencerOptions so;
  so.command_timeout = bench_file.probe.command_timeout;
  so.probe_timeout = bench_file.probe.frame_timeout;
  so.max_crc_errors_per_point = bench_file.probe.max_crc_errors_per_point;
  so.poll_period = bench_file.turntable.poll;
  so.gyro_limit = bench_file.probe.gyro_limit_deg_per_s * units::kDeg;
  so.accel_limit = bench_file.probe.accel_limit_g * units::kStandardGravity;
  so.rest_rate = bench_file.probe.rest_rate_deg_per_s * units::kDeg;
  so.stop_request = &g_stop;
  struct sigaction sa{};
  sa.sa_handler = request_stop;
  sigemptyset(&sa.sa_mask);
  ::sigaction(SIGINT, &sa, nullptr);
  ::sigaction(SIGTERM, &sa, nullptr);
  ProgressDisplay display(log);
  bench::Sequencer sequencer(
      stand, *probe, *store, *op, so, [&](const bench::Progress& p) { display(p); },
      [&](bench::LogLevel level, const std::string& line) {
        display.clear();
        if (level == bench::LogLevel::Warning) log->warn("{}", line);
        else log->info("{}", line);
      });

  bench::RunState end;
  try {
    end = sequencer.run(plan, id, bench_file.site);
  } catch (const std::exception& e) {
    display.clear();
    stand.quick_stop_all();
    log->error("run {} stopped: {}", id, e.what());
    try {
      store->set_status(id, "held");
      store->log_event(id, std::string("stopped: ") + e.what());
    } catch (const std::exception& also) {
      log->error("and the run's status could not be recorded: {}", also.what());
    }
    log->error("resume with: fogcal {} --bench {} --store {} --resume --run {}", o.check ? "verify" : "run", o.bench_path,
               o.store_path, id);
    return {3, id, stand.counts_per_rev()};
  }
  display.clear();
  if (end == bench::RunState::Complete) {
    if (!o.check) log->info("run {} complete; solve with: fogcal solve --store {} --run {}", id, o.store_path, id);
    return {0, id, stand.counts_per_rev()};
  }
  log->warn("run {} {}; resume with: fogcal {} --bench {} --store {} --resume --run {}", id,
            end == bench::RunState::Aborted ? "aborted" : "held", o.check ? "verify" : "run", o.bench_path, o.store_path, id);
  return {3, id, stand.counts_per_rev()};
}

void add_run_options(CLI::App* cmd, RunOptions& o, bool plan_required_unless_resume) {
  cmd->add_option("--bench", o.bench_path, "Bench file (TOML, docs/bench-file.md)")->required();
  cmd->add_option("--plan", o.plan_path,
                  plan_required_unless_resume ? "Plan file (TOML, docs/plan-format.md); with --resume, optional and checked"
                                              : "Plan file (TOML, docs/plan-format.md)");
  cmd->add_option("--store", o.store_path, "Run store (SQLite), created if missing; the log goes to STORE.log")->required();
  cmd->add_option("--turntable", o.turntable_uri, "Stand URI, e.g. tcp://127.0.0.1:1502 or rtu:///dev/pts/5?baud=115200");
  cmd->add_option("--probe", o.probe_uri, "Probe URI, e.g. tcp://127.0.0.1:4001 or serial:///dev/pts/6?baud=115200");
  cmd->add_flag("--resume", o.resume, "Continue an unfinished run from its first incomplete step");
  cmd->add_option("--run", o.run_id, "With --resume: the run to continue (default: the latest unfinished)");
  cmd->add_option("--operator", o.operator_kind, "console (a person at the terminal) or auto (script for fogcal-sim)")
      ->check(CLI::IsMember({"console", "auto"}));
  cmd->add_option("--sim-control", o.sim_control, "fogcal-sim's control port HOST:PORT, for --operator auto");
}

void add_run_command(CLI::App& app) {
  auto o = std::make_shared<RunOptions>();
  CLI::App* cmd = app.add_subcommand("run", "Run a plan on a stand and a probe into a run store");
  add_run_options(cmd, *o, true);
  cmd->callback([o] {
    const int rc = execute_run(*o).exit_code;
    if (rc != 0) throw CLI::RuntimeError(rc);
  });
}

}  // namespace fogcal::cli
