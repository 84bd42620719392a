#pragma once
// Runs a plan on an in-process World, as a bench would, and returns the observations.
// No wires, no real time: used by `fogcal simulate` and the solver tests.

#include <functional>

#include "fogcal/calib/error_prediction.hpp"
#include "fogcal/calib/observations.hpp"
#include "fogcal/calib/plan.hpp"
#include "fogcal/sim/world.hpp"

namespace fogcal::sim {

/// Receives the frames of the plan's record steps, each with its step, in order as they are made.
using RecordSink = std::function<void(const calib::RecordStep& step, const Frame& frame)>;

/// Executes the plan. Static points and turns become observations; the frames of record steps
/// go to `record` (dropped if it is empty).
calib::Observations run_plan(World& world, const calib::Plan& plan, const RecordSink& record = {});

/// The noise model a solver's error prediction needs, as this world generates it.
calib::ProbeNoiseModel noise_model_of(const WorldConfig& config);

}  // namespace fogcal::sim
