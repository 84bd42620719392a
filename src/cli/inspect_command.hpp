#pragma once
#include <CLI/CLI.hpp>

namespace fogcal::cli {
void add_inspect_command(CLI::App& app);
}
