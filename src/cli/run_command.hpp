#pragma once
// fogcal run: a plan on a stand and a probe into a run store (docs/sequencer.md). Its work is
// shared with fogcal verify, which runs a plan of verification stations the same way.
#include <CLI/CLI.hpp>
#include <cstdint>

#include "fogcal/bench/run_session.hpp"

namespace fogcal::cli {

struct RunOutcome {
  int exit_code = 0;                         // 0 complete, 3 held or unreachable
  std::int64_t run = 0;                      // 0: no run began
  std::uint32_t encoder_counts_per_rev = 0;  // the stand's, 0 if it does not say
};

/// Executes (or resumes) the run (bench::RunSession, the sequencer, the progress display and the
/// log); InputError or StoreError for bad input.
RunOutcome execute_run(const bench::RunRequest& request);

/// The command-line options both commands take (--bench, --plan, --store, URIs, --resume, --run,
/// --operator, --sim-control).
void add_run_options(CLI::App* command, bench::RunRequest& request);

void add_run_command(CLI::App& app);

}  // namespace fogcal::cli
