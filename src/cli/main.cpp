// fogcal: calibration bench for fibre-optic-gyro inclinometer probes.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>

#include "fogcal/bench/build_info.hpp"
#include "fogcal/bench/plan_file.hpp"
#include "fogcal/bench/run_store.hpp"
#include "allan_command.hpp"
#include "export_command.hpp"
#include "inspect_command.hpp"
#include "parse_errors.hpp"
#include "run_command.hpp"
#include "plan_command.hpp"
#include "points_command.hpp"
#include "report_command.hpp"
#include "runs_command.hpp"
#include "simulate_command.hpp"
#include "solve_command.hpp"
#include "upload_command.hpp"
#include "verify_command.hpp"

int main(int argc, char** argv) {
  CLI::App app{"fogcal: calibration bench for fibre-optic-gyro inclinometer probes"};
  app.set_version_flag("--version", std::string("fogcal ") + fogcal::bench::software_version() + " (commit " +
                                         fogcal::bench::git_commit() + ")");
  app.require_subcommand(1);
  fogcal::cli::add_simulate_command(app);
  fogcal::cli::add_allan_command(app);
  fogcal::cli::add_runs_command(app);
  fogcal::cli::add_points_command(app);
  fogcal::cli::add_solve_command(app);
  fogcal::cli::add_run_command(app);
  fogcal::cli::add_export_command(app);
  fogcal::cli::add_inspect_command(app);
  fogcal::cli::add_upload_command(app);
  fogcal::cli::add_verify_command(app);
  fogcal::cli::add_report_command(app);
  fogcal::cli::add_plan_command(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::RuntimeError& e) {  // a subcommand finished with this exit code
    return e.get_exit_code();
  } catch (const CLI::ParseError& e) {
    return fogcal::cli::report_parse_error(app, e);
  } catch (const fogcal::bench::InputError& e) {
    std::fprintf(stderr, "fogcal: %s\n", e.what());
    return 2;
  } catch (const fogcal::bench::StoreError& e) {
    std::fprintf(stderr, "fogcal: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "fogcal: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
