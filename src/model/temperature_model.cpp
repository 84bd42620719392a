#include "fogcal/model/temperature_model.hpp"

#include <cmath>
#include <stdexcept>

namespace fogcal::model {

namespace {

const ParameterBlock& block_of(int coefficient) {
  for (const ParameterBlock& b : coefficient_blocks::kAll)
    if (coefficient >= b.offset && coefficient < b.end()) return b;
  throw std::invalid_argument("temperature model: coefficient index " + std::to_string(coefficient) +
                              " is outside the layout (0 to " + std::to_string(kCoefficientCount - 1) + ")");
}

}  // namespace

std::array<double, kCoefficientCount> values_at(const std::array<double, kCoefficientCount>& reference_values,
                                                const TemperatureModel& model, double temperature) {
  std::array<double, kCoefficientCount> v = reference_values;
  const double dt = temperature - model.reference_temperature;
  for (const TemperatureTerm& term : model.terms)
    v[static_cast<std::size_t>(term.coefficient)] += temperature_offset(term.slopes.data(), term.degree(), dt);
  return v;
}

CoefficientSet coefficients_at(const CoefficientSet& at_reference, const TemperatureModel& model, double temperature) {
  if (model.empty()) return at_reference;
  const std::array<double, kCoefficientCount> v = values_at(coefficient_values(at_reference), model, temperature);
  return coefficients_from_values(v.data(), at_reference.nominal);
}

void validate(const TemperatureModel& model) {
  if (!std::isfinite(model.reference_temperature))
    throw std::invalid_argument("temperature model: the reference temperature is not finite");
  std::array<bool, kCoefficientCount> seen{};
  for (const TemperatureTerm& term : model.terms) {
    block_of(term.coefficient);
    const std::string name = coefficient_name(term.coefficient);
    if (seen[static_cast<std::size_t>(term.coefficient)])
      throw std::invalid_argument("temperature model: " + name + " has two polynomials");
    seen[static_cast<std::size_t>(term.coefficient)] = true;
    if (term.degree() < 1 || term.degree() > kMaxTemperatureDegree)
      throw std::invalid_argument("temperature model: " + name + " has degree " + std::to_string(term.degree()) +
                                  ", expected 1 to " + std::to_string(kMaxTemperatureDegree));
    for (double a : term.slopes)
      if (!std::isfinite(a)) throw std::invalid_argument("temperature model: " + name + " has a non-finite term");
  }
}

std::string coefficient_name(int coefficient) {
  const ParameterBlock& b = block_of(coefficient);
  return b.element_name(coefficient - b.offset);
}

int coefficient_index(const std::string& name) {
  for (const ParameterBlock& b : coefficient_blocks::kAll)
    for (int k = 0; k < b.size(); ++k)
      if (b.element_name(k) == name) return b.offset + k;
  return -1;
}

std::string temperature_term_name(int coefficient, int power) {
  return coefficient_name(coefficient) + ".tc" + std::to_string(power);
}

std::string temperature_term_unit(int coefficient, int power) {
  return std::string(block_of(coefficient).unit) + "_per_degC" + (power > 1 ? std::to_string(power) : "");
}

std::optional<TemperatureTermName> parse_temperature_term_name(const std::string& name) {
  const auto at = name.rfind(".tc");
  if (at == std::string::npos || at + 4 != name.size() || name[at + 3] < '1' || name[at + 3] > '0' + kMaxTemperatureDegree)
    return std::nullopt;
  const int coefficient = coefficient_index(name.substr(0, at));
  if (coefficient < 0) return std::nullopt;
  return TemperatureTermName{coefficient, name[at + 3] - '0'};
}

std::vector<int> default_temperature_dependent() {
  namespace b = coefficient_blocks;
  std::vector<int> out;
  for (const ParameterBlock& block : {b::kAccelBias, b::kAccelScaleError, b::kGyroBias, b::kGyroScaleError})
    for (int k = 0; k < block.size(); ++k) out.push_back(block.offset + k);
  return out;
}

}  // namespace fogcal::model
