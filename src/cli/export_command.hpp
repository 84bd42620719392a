#pragma once
#include <CLI/CLI.hpp>

namespace fogcal::cli {
void add_export_command(CLI::App& app);
}
