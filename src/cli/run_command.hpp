#pragma once
#include <CLI/CLI.hpp>

namespace fogcal::cli {
void add_run_command(CLI::App& app);
}
