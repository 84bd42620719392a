#pragma once
// Command-line errors as every other bad input (docs/errors.md): one line naming the command and
// what is wrong, exit 2. An unknown option or subcommand is named as such, with the nearest valid
// one; CLI11's own codes (105 validation, 106 required, 109 extras, …) are not exit codes of fogcal.

#include <CLI/CLI.hpp>

namespace fogcal::cli {

/// Prints `e` for `app` (help and version as CLI11 does, exit 0; anything else one line on stderr)
/// and returns the exit code.
int report_parse_error(const CLI::App& app, const CLI::ParseError& e);

}  // namespace fogcal::cli
