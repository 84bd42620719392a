#pragma once
// Probe truth files (JSON), docs/truth-file.md: the coefficients a simulated probe carries.

#include <map>
#include <optional>
#include <string>

#include "fogcal/model/sensor_model.hpp"

namespace fogcal::bench {

/// Reads {"coefficients": [{"name", "unit", "truth"}, ...]} — the shape `fogcal simulate --json`
/// prints — with all 33 coefficients in engineering units. Throws InputError (one line naming the
/// file and the entry).
model::CoefficientSet load_truth_coefficients(const std::string& path, const model::NominalScales& nominal = {});

/// The truth's temperature model (docs/truth-file.md `temperature_model`): its reference
/// temperature (°C) and each term a_K by name ("accel.x.bias.tc1", in its unit); a term not listed
/// is 0.
struct TruthTemperatureModel {
  double reference_degc = 25.0;
  std::map<std::string, double> terms;
};
/// Empty when the file has no `temperature_model`. Throws InputError (one line naming the file and
/// the entry) for a malformed one: a term not of a coefficient, a power outside 1…3, a unit other
/// than the term's, a value not finite, a term given twice.
std::optional<TruthTemperatureModel> load_truth_temperature_model(const std::string& path);

}  // namespace fogcal::bench
