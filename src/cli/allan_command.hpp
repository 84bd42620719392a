#pragma once
#include <CLI/CLI.hpp>

namespace fogcal::cli {
void add_allan_command(CLI::App& app);
}
