#pragma once
// The plan file (docs/plan-format.md) of a calib::PlanDesign: what `fogcal plan optimize` writes.
// Reading it back with parse_plan gives calib::to_plan(design) (tests/plan_design_test.cpp).

#include <string>
#include <vector>

#include "fogcal/calib/plan_design.hpp"

namespace fogcal::bench {

/// The TOML text; `comment` lines go first, each as "# LINE". Every position's dwell and settle
/// are written out (no reliance on defaults).
std::string plan_toml(const calib::PlanDesign& design, const std::vector<std::string>& comment);

}  // namespace fogcal::bench
