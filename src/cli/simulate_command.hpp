#pragma once
#include <CLI/CLI.hpp>

namespace fogcal::cli {
void add_simulate_command(CLI::App& app);
}
