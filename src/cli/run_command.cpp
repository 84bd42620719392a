// fogcal run: execute a plan on a stand and a probe, into a run store (docs/sequencer.md).
#include "run_command.hpp"
#include "command.hpp"

#include <spdlog/sinks/basic_file_sink.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>
#include <signal.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <iostream>

#include "fogcal/bench/modbus_chamber.hpp"
#include "fogcal/bench/modbus_turntable.hpp"
#include "fogcal/bench/operators.hpp"
#include "fogcal/bench/probe_link.hpp"
#include "fogcal/bench/run_session.hpp"
#include "fogcal/bench/sequencer.hpp"

namespace fogcal::cli {

namespace {

/// Set by SIGINT/SIGTERM: the sequencer stops at the next frame, commits what it has, stops the
/// stand and leaves the run resumable.
std::atomic<bool> g_stop{false};
extern "C" void request_stop(int) { g_stop.store(true); }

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
    char line[320];
    // With a chamber: the probe's block against the set point (and its rate while soaking).
    const std::string thermal =
        p.set_point_degc ? "  block " + fixed(p.block_degc, 2) + "/" + fixed(*p.set_point_degc, 1) + " degC" +
                               (p.state == bench::RunState::Soaking && std::isfinite(p.block_rate_degc_per_min)
                                    ? " (" + fixed(p.block_rate_degc_per_min, 3) + " degC/min)"
                                    : "")
                         : "";
    std::snprintf(line, sizeof line, "step %zu/%zu  %-10s %-3s %s table %8.3f deg  frames %zu/%zu%s  elapsed %s  ETA %s",
                  p.step + 1, p.step_count, bench::to_string(p.state), p.position.c_str(),
                  p.heading_deg ? ("heading " + fixed(*p.heading_deg, 0) + " deg").c_str() : "", p.table_angle_deg, p.frames,
                  p.frames_wanted, thermal.c_str(), clock(p.elapsed_s).c_str(), clock(p.eta_s).c_str());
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

RunOutcome execute_run(const bench::RunRequest& request) {
  // Everything that can be checked is checked before anything is written or connected.
  bench::PreparedRun prepared = bench::prepare_run(request, STDIN_FILENO);
  const auto log = make_logger(request.store_path);
  ProgressDisplay display(log);
  const auto log_line = [&](const std::string& line, bool warning) {
    display.clear();
    log->log(warning ? spdlog::level::warn : spdlog::level::info, "{}", line);
  };
  bench::RunSession session(std::move(prepared), log_line);

  bench::ModbusTurntable stand(session.bench().turntable);
  stand.set_event_sink([&](const std::string& line) { session.record(line, true); });
  const std::unique_ptr<bench::ProbeLink> probe = bench::make_probe_link(session.bench().probe.uri);
  try {
    session.connect(stand, *probe);
  } catch (const bench::BenchUnreachable&) {
    return {3, session.run_id(), 0};  // logged, with what to do
  }

  // The chamber, for a plan with temperature set points (prepare_run checked the bench has one).
  std::unique_ptr<bench::ModbusChamber> chamber;
  if (!session.plan().temperatures.empty()) {
    chamber = std::make_unique<bench::ModbusChamber>(*session.bench().chamber);
    chamber->set_event_sink([&](const std::string& line) { session.record(line, true); });
  }

  std::unique_ptr<bench::Operator> op;
  if (request.operator_kind == "auto")
    op = std::make_unique<bench::SimulatorOperator>(request.sim_control, 3, std::chrono::milliseconds(1000),
                                                    std::chrono::milliseconds(300));
  else
    op = std::make_unique<bench::ConsoleOperator>(std::cin, std::cerr, STDIN_FILENO, &g_stop);

  const bench::BenchFile& bench_file = session.bench();
  bench::SequencerOptions so;
  so.command_timeout = bench_file.probe.command_timeout;
  so.probe_timeout = bench_file.probe.frame_timeout;
  so.max_crc_errors_per_point = bench_file.probe.max_crc_errors_per_point;
  so.poll_period = bench_file.turntable.poll;
  so.gyro_limit = bench_file.probe.gyro_limit_deg_per_s * units::kDeg;
  so.accel_limit = bench_file.probe.accel_limit_g * units::kStandardGravity;
  so.rest_rate = bench_file.probe.rest_rate_deg_per_s * units::kDeg;
  so.probe_type = bench_file.probe.type;  // [probe.type]; a resumed run's agree (bench::prepare_run)
  so.stop_request = &g_stop;
  if (bench_file.chamber) so.chamber_poll_period = bench_file.chamber->poll;
  struct sigaction sa{};
  sa.sa_handler = request_stop;
  sigemptyset(&sa.sa_mask);
  ::sigaction(SIGINT, &sa, nullptr);
  ::sigaction(SIGTERM, &sa, nullptr);
  bench::Sequencer sequencer(
      stand, *probe, session.store(), *op, so, [&](const bench::Progress& p) { display(p); },
      [&](bench::LogLevel level, const std::string& line) { log_line(line, level == bench::LogLevel::Warning); });
  sequencer.set_chamber(chamber.get());

  bench::RunState end;
  try {
    end = sequencer.run(session.plan(), session.run_id(), bench_file.site);
  } catch (const std::exception& e) {
    display.clear();
    stand.quick_stop_all();
    log->error("{}", session.stopped(e.what()));
    return {3, session.run_id(), stand.counts_per_rev()};
  }
  display.clear();
  if (end == bench::RunState::Complete) {
    log->info("{}", session.closing_line(end));
    return {0, session.run_id(), stand.counts_per_rev()};
  }
  log->warn("{}", session.closing_line(end));
  return {3, session.run_id(), stand.counts_per_rev()};
}

void add_run_options(CLI::App* cmd, bench::RunRequest& r) {
  bench::RunRequest* o = &r;
  cmd->add_option("--bench", o->bench_path, "Bench file (TOML, docs/bench-file.md)")->required();
  cmd->add_option("--plan", o->plan_path, "Plan file (TOML, docs/plan-format.md); with --resume, optional and checked");
  cmd->add_option("--store", o->store_path, "Run store (SQLite), created if missing; the log goes to STORE.log")->required();
  cmd->add_option("--turntable", o->turntable_uri,
                  "Stand URI, e.g. tcp://127.0.0.1:1502 or rtu:///dev/pts/5?baud=115200 (default: the resumed run's, "
                  "else the bench file's)");
  cmd->add_option("--probe", o->probe_uri,
                  "Probe URI, e.g. tcp://127.0.0.1:4001 or serial:///dev/pts/6?baud=115200 (default: the resumed "
                  "run's, else the bench file's)");
  cmd->add_option("--chamber", o->chamber_uri,
                  "Thermal chamber URI, for a plan with temperature set points, e.g. tcp://127.0.0.1:1503 (default: the "
                  "bench file's [chamber])");
  cmd->add_flag("--resume", o->resume, "Continue an unfinished run from its first incomplete step");
  cmd->add_option("--run", o->run, "With --resume: the run to continue (default: the latest unfinished)");
  cmd->add_option("--operator", o->operator_kind, "console (a person at the terminal) or auto (script for fogcal-sim)")
      ->check(CLI::IsMember({"console", "auto"}));
  cmd->add_option("--sim-control", o->sim_control, "fogcal-sim's control port HOST:PORT, for --operator auto");
}

void add_run_command(CLI::App& app) {
  auto [cmd, o] = add_command<bench::RunRequest>(app, "run", "Run a plan on a stand and a probe into a run store",
                                                 [](const bench::RunRequest& r) { return execute_run(r).exit_code; });
  add_run_options(cmd, *o);
}

}  // namespace fogcal::cli
