#pragma once
// Runs a plan on an in-process World, as a bench would, and returns the observations.
// No wires, no real time: used by `fogcal simulate` and the solver tests.

#include <cstddef>
#include <functional>

#include "fogcal/calib/error_prediction.hpp"
#include "fogcal/calib/observations.hpp"
#include "fogcal/calib/plan.hpp"
#include "fogcal/sim/world.hpp"

namespace fogcal::sim {

/// Sees every frame the world produces while a plan runs: the plan step's index, the frame, and
/// whether the frame is one the step summarises or records (a static dwell, a turn's window, a
/// record step's frames, a station's dwell) rather than one of moving or settling. Record steps
/// and verification stations add no observation: their frames reach only the observer.
using FrameObserver = std::function<void(std::size_t step, const Frame& frame, bool summarised)>;

calib::Observations run_plan(World& world, const calib::Plan& plan, const FrameObserver& observer = {});

/// The noise model a solver's error prediction needs, as this world generates it.
calib::ProbeNoiseModel noise_model_of(const WorldConfig& config);

}  // namespace fogcal::sim
