#pragma once
#include <CLI/CLI.hpp>

namespace fogcal::cli {
void add_upload_command(CLI::App& app);
}
