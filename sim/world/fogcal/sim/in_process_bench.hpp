#pragma once
// Runs a plan on an in-process World, as a bench would, and returns the observations.
// No wires, no real time: used by `fogcal simulate` and the solver tests.

#include "fogcal/calib/observations.hpp"
#include "fogcal/calib/plan.hpp"
#include "fogcal/sim/world.hpp"

namespace fogcal::sim {

calib::Observations run_plan(World& world, const calib::Plan& plan);

}  // namespace fogcal::sim
