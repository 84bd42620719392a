#pragma once
// Runs a plan on an in-process World, as a bench would, and returns the observations.
// No wires, no real time: used by `fogcal simulate` and the solver tests.

#include "fogcal/calib/error_prediction.hpp"
#include "fogcal/calib/observations.hpp"
#include "fogcal/calib/plan.hpp"
#include "fogcal/sim/world.hpp"

namespace fogcal::sim {

calib::Observations run_plan(World& world, const calib::Plan& plan);

/// The noise model a solver's error prediction needs, as this world generates it.
calib::ProbeNoiseModel noise_model_of(const WorldConfig& config);

}  // namespace fogcal::sim
