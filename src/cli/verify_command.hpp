#pragma once
#include <CLI/CLI.hpp>

namespace fogcal::cli {
void add_verify_command(CLI::App& app);
}
