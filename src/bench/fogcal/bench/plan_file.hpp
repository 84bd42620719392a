#pragma once
// Plan files (TOML), docs/plan-format.md.

#include <string>

#include "fogcal/bench/input_error.hpp"
#include "fogcal/calib/plan.hpp"

namespace fogcal::bench {

/// Reads and checks a plan. Throws InputError.
calib::Plan load_plan(const std::string& path);
calib::Plan parse_plan(const std::string& text, const std::string& source_name);

}  // namespace fogcal::bench
