#pragma once
#include <CLI/CLI.hpp>

namespace fogcal::cli {
void add_points_command(CLI::App& app);
}
