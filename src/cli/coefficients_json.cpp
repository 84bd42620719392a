#include "coefficients_json.hpp"

#include <stdexcept>

namespace fogcal::cli {

nlohmann::json coefficient_json(const model::EngineeringValue& estimate, const model::EngineeringValue* truth) {
  nlohmann::json c{{"name", estimate.name}, {"unit", estimate.unit}, {"estimate", estimate.value}};
  if (truth) {
    if (truth->name != estimate.name || truth->unit != estimate.unit)
      throw std::logic_error("coefficient_json: truth " + truth->name + " against estimate " + estimate.name);
    c["truth"] = truth->value;
    c["error"] = estimate.value - truth->value;
  }
  return c;
}

nlohmann::json coefficients_json(const std::vector<model::EngineeringValue>& estimate,
                                 const std::vector<model::EngineeringValue>* truth) {
  if (truth && truth->size() != estimate.size()) throw std::logic_error("coefficients_json: sizes differ");
  nlohmann::json a = nlohmann::json::array();
  for (std::size_t i = 0; i < estimate.size(); ++i) a.push_back(coefficient_json(estimate[i], truth ? &(*truth)[i] : nullptr));
  return a;
}

}  // namespace fogcal::cli
