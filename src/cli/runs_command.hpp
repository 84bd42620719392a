#pragma once
#include <CLI/CLI.hpp>

namespace fogcal::cli {
void add_runs_command(CLI::App& app);
}
