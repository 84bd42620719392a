#pragma once
#include <CLI/CLI.hpp>

namespace fogcal::cli {
/// `fogcal plan time | predict | optimize` (docs/plan-design.md).
void add_plan_command(CLI::App& app);
}
