#pragma once
// fogcal run: a plan on a stand and a probe into a run store (docs/sequencer.md). Its work is
// shared with fogcal verify, which runs a plan of verification stations the same way.
#include <CLI/CLI.hpp>
#include <cstdint>
#include <functional>
#include <string>

#include "fogcal/bench/bench_file.hpp"
#include "fogcal/bench/modbus_turntable.hpp"
#include "fogcal/calib/plan.hpp"
#include "fogcal/wire/probe_protocol.hpp"

namespace fogcal::cli {

struct RunOptions {
  std::string bench_path, plan_path, store_path, turntable_uri, probe_uri, operator_kind = "console", sim_control;
  bool resume = false;
  std::int64_t run_id = 0;
  /// Called once the stand and the probe answered and before anything is written to the store:
  /// throw bench::InputError to refuse (verify checks the probe and the plan here).
  std::function<void(const bench::BenchFile&, const calib::Plan&, const wire::probe::Identity&, const bench::ModbusTurntable&)> check;
};

struct RunOutcome {
  int exit_code = 0;            // 0 complete, 3 held
  std::int64_t run = 0;
  std::uint32_t encoder_counts_per_rev = 0;  // the stand's, 0 if it does not say
};

/// Executes (or resumes) the run; InputError for bad input.
RunOutcome execute_run(const RunOptions& options);

/// The command-line options both commands take (--bench, --plan, --store, URIs, --resume, --run,
/// --operator, --sim-control).
void add_run_options(CLI::App* command, RunOptions& options, bool plan_required_unless_resume);

void add_run_command(CLI::App& app);

}  // namespace fogcal::cli
