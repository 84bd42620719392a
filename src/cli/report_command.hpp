#pragma once
#include <CLI/CLI.hpp>

namespace fogcal::cli {
void add_report_command(CLI::App& app);
}
