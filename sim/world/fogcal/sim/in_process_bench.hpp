#pragma once
// Runs a plan on an in-process World, as a bench would, and returns the observations.
// No wires, no real time: used by `fogcal simulate` and the solver tests.

#include <cstddef>
#include <functional>
#include <vector>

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

/// One temperature of an in-process run over temperature: the probe's block is at `temperature`
/// (°C) when the plan starts there and drifts at `drift_per_hour` (°C per hour of probe time)
/// while it runs, as a block still approaching its soak does; each point keeps its own mean.
struct TemperatureSetPoint {
  double temperature = 25.0;
  double drift_per_hour = 0.0;
};

/// Runs the whole plan at each set point in turn (no soak is simulated: the block is set to the
/// set point's temperature at once) and returns the observations of all of them, in order; the
/// observer's step index counts on across set points.
calib::Observations run_plan_at_temperatures(World& world, const calib::Plan& plan,
                                             const std::vector<TemperatureSetPoint>& set_points,
                                             const FrameObserver& observer = {});

/// The noise model a solver's error prediction needs, as this world generates it.
calib::ProbeNoiseModel noise_model_of(const WorldConfig& config);

}  // namespace fogcal::sim
