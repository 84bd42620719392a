#pragma once
#include <CLI/CLI.hpp>

namespace fogcal::cli {
void add_solve_command(CLI::App& app);
}
