// The probe's temperatures during a calibration run, read from its store: what the coefficient
// file says it was calibrated at (docs/coefficient-file.md).
#pragma once

#include <cstdint>

#include "fogcal/bench/coefficient_file.hpp"
#include "fogcal/bench/run_store.hpp"

namespace fogcal::bench {

/// Over the frames of every completed step's summarised attempt of `run`. StoreError when the run
/// has no frames.
CalibrationTemperatures calibration_temperatures(const RunStore& store, std::int64_t run);

}  // namespace fogcal::bench
