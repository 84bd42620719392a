#pragma once
// The temperature model (docs/model.md §Temperature model): each temperature-dependent coefficient
// is a polynomial of degree ≤ 3 in the probe's block temperature about a reference temperature,
//
//   v_i(T) = v_i(T0) + Σ_{k=1..d_i} a_ik · (T − T0)^k
//
// in the coefficient's own engineering unit (coefficient_layout.hpp): a_ik in unit/°C^k (µg/°C,
// ppm/°C, °/h/°C …). The coefficients at T0 are an ordinary CoefficientSet; evaluated at a point's
// own temperature, the model gives the CoefficientSet at that temperature. Pure math: the
// simulator's truth, the joint fit, the coefficient file and the probe's correction use it.

#include <array>
#include <optional>
#include <string>
#include <vector>

#include "fogcal/model/coefficient_layout.hpp"
#include "fogcal/model/sensor_model.hpp"

namespace fogcal::model {

/// Highest degree of a temperature polynomial.
inline constexpr int kMaxTemperatureDegree = 3;

/// One temperature-dependent coefficient: its index in the layout (coefficient_values order) and
/// the polynomial's coefficients a_1 … a_d (d = slopes.size() ≤ 3), in unit/°C^k.
struct TemperatureTerm {
  int coefficient = 0;
  std::vector<double> slopes;
  int degree() const { return static_cast<int>(slopes.size()); }
};

struct TemperatureModel {
  double reference_temperature = 25.0;  // T0, °C
  std::vector<TemperatureTerm> terms;   // at most one per coefficient; none: no temperature dependence
  bool empty() const { return terms.empty(); }
};

/// Σ a_k · dt^k for k = 1 … degree, for any scalar type of the slopes (the joint fit's Jets).
template <class T>
T temperature_offset(const T* slopes, int degree, double dt) {
  T sum = T(0.0);
  double power = 1.0;
  for (int k = 0; k < degree; ++k) {
    power *= dt;
    sum += slopes[k] * power;
  }
  return sum;
}

/// The engineering values at `temperature` (°C) from those at the reference temperature.
std::array<double, kCoefficientCount> values_at(const std::array<double, kCoefficientCount>& reference_values,
                                                const TemperatureModel& model, double temperature);

/// The coefficients at `temperature` (°C) from those at the reference temperature (`at_reference`).
/// With an empty model: `at_reference` itself.
CoefficientSet coefficients_at(const CoefficientSet& at_reference, const TemperatureModel& model, double temperature);

/// Throws std::invalid_argument naming what is wrong: a coefficient index outside the layout, one
/// named twice, a degree outside 1…3, a non-finite slope or reference temperature.
void validate(const TemperatureModel& model);

/// Name and unit of a_k of coefficient `coefficient` (k = power, 1…3): e.g. "accel.x.bias.tc1" in
/// "ug_per_degC", "gyro.z.scale_error.tc2" in "ppm_per_degC2".
std::string temperature_term_name(int coefficient, int power);
std::string temperature_term_unit(int coefficient, int power);
/// The inverse of temperature_term_name: the coefficient and power "gyro.z.bias.tc2" names, or
/// nullopt for any string temperature_term_name does not give (an unknown coefficient, a power
/// other than 1, 2, 3, anything after it).
struct TemperatureTermName {
  int coefficient = 0;
  int power = 1;
};
std::optional<TemperatureTermName> parse_temperature_term_name(const std::string& name);
/// Name of coefficient `coefficient` of the layout ("accel.x.bias"), and its index from the name
/// (−1 if no coefficient has it).
std::string coefficient_name(int coefficient);
int coefficient_index(const std::string& name);

/// The coefficients that depend on temperature unless told otherwise: accelerometer bias and
/// scale error, gyro bias and scale error (12, in layout order).
std::vector<int> default_temperature_dependent();

}  // namespace fogcal::model
