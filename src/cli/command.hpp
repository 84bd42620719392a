#pragma once
// How a subcommand is registered: its options filled into one shared `Options`, its action run
// on them when CLI11 picks it, and the action's exit code carried out to main() as a
// CLI::RuntimeError (main returns it). The options the offline commands share (--store, --run)
// are said once here.

#include <CLI/CLI.hpp>

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <utility>

namespace fogcal::cli {

/// Runs `action(const Options&)` (returns the exit code) on `options` when `c` is picked.
template <class Options, class Action>
void set_action(CLI::App* c, std::shared_ptr<Options> options, Action action) {
  c->callback([options, action] { throw CLI::RuntimeError(action(*options)); });
}

/// Adds subcommand `name` to `parent`, its action `action` run on the options it fills. Returns
/// the subcommand (to add the options to) and the options.
template <class Options, class Action>
std::pair<CLI::App*, std::shared_ptr<Options>> add_command(CLI::App& parent, const std::string& name,
                                                           const std::string& description, Action action) {
  auto options = std::make_shared<Options>();
  CLI::App* c = parent.add_subcommand(name, description);
  set_action(c, options, action);
  return {c, options};
}

/// --store FILE: the run store an offline command reads.
inline CLI::Option* add_store_option(CLI::App* c, std::string& path,
                                     const std::string& help = "Run store (SQLite, docs/run-store.md)") {
  return c->add_option("--store", path, help);
}

/// --run ID: the run of the store it works on (select_run: the latest unless given).
inline CLI::Option* add_run_option(CLI::App* c, std::optional<std::int64_t>& run,
                                   const std::string& help = "Run id (default: the latest run)") {
  return c->add_option("--run", run, help);
}

}  // namespace fogcal::cli
