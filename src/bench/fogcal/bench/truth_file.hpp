#pragma once
// Probe truth files (JSON), docs/truth-file.md: the coefficients a simulated probe carries.

#include <string>

#include "fogcal/model/sensor_model.hpp"

namespace fogcal::bench {

/// Reads {"coefficients": [{"name", "unit", "truth"}, ...]} — the shape `fogcal simulate --json`
/// prints — with all 33 coefficients in engineering units. Throws InputError (one line naming the
/// file and the entry).
model::CoefficientSet load_truth_coefficients(const std::string& path, const model::NominalScales& nominal = {});

}  // namespace fogcal::bench
