#pragma once
// The coefficient entries every command's --json prints (`fogcal simulate`, `fogcal solve`), so
// that scripts and truth files (docs/truth-file.md) read them all alike.

#include <nlohmann/json.hpp>
#include <vector>

#include "fogcal/model/sensor_model.hpp"

namespace fogcal::cli {

/// {"name", "unit", "estimate"} and, when the truth is known, "truth" and "error" (estimate − truth).
nlohmann::json coefficient_json(const model::EngineeringValue& estimate, const model::EngineeringValue* truth);
/// The array of them, in engineering_values order; `truth` null or of the same order.
nlohmann::json coefficients_json(const std::vector<model::EngineeringValue>& estimate,
                                 const std::vector<model::EngineeringValue>* truth);

}  // namespace fogcal::cli
