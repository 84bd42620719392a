#include "fogcal/bench/truth_file.hpp"

#include <cmath>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "fogcal/bench/input_error.hpp"
#include "fogcal/model/temperature_model.hpp"
#include "fogcal/model/units.hpp"

namespace fogcal::bench {

namespace {

std::string number_text(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

// What a probe's coefficients can be (docs/truth-file.md): a scale error above −10⁶ ppm (a
// positive scale), misalignments within ±90° (they are the asin of an axis component) whose two
// per sensor leave a unit axis (the sum of their squared sines at most 1).
void check_describes_a_probe(const std::string& path, const std::vector<model::EngineeringValue>& values) {
  std::map<std::string, double> misalign_sin2;  // per sensor ("accel.x"): the sum of sin²
  for (const model::EngineeringValue& v : values) {
    const std::string value = number_text(v.value) + " " + v.unit;
    if (v.unit == "ppm" && !(v.value > -1e6))
      throw InputError(path + ": " + v.name + ": " + value + " leaves no positive scale (must be above -1000000)");
    if (v.unit == "arcsec") {
      if (!(std::abs(v.value) <= 90.0 * 3600.0))
        throw InputError(path + ": " + v.name + ": " + value + " is beyond ±90° (324000 arcsec)");
      const double s = std::sin(v.value * units::kArcsec);
      misalign_sin2[v.name.substr(0, v.name.rfind('.'))] += s * s;
    }
  }
  for (const auto& [sensor, sum] : misalign_sin2)
    if (!(sum <= 1.0))
      throw InputError(path + ": " + sensor + ": its two misalignments leave no unit axis (the sum of their squared "
                       "sines is " + number_text(sum) + ", must be at most 1)");
}

/// The truth file's JSON, or an InputError naming the file and what is wrong with it.
nlohmann::json read_truth_json(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path + ": cannot open truth file");
  try {
    return nlohmann::json::parse(in);
  } catch (const nlohmann::json::parse_error& e) {
    throw InputError(path + ": not valid JSON at byte " + std::to_string(e.byte));
  } catch (const nlohmann::json::out_of_range&) {  // a number beyond a double's range, e.g. 1e400
    throw InputError(path + ": a number is beyond the range of a double (about ±1.8e308)");
  }
}

}  // namespace

model::CoefficientSet load_truth_coefficients(const std::string& path, const model::NominalScales& nominal) {
  const nlohmann::json j = read_truth_json(path);
  if (!j.is_object() || !j.contains("coefficients") || !j["coefficients"].is_array())
    throw InputError(path + ": expected an object with a \"coefficients\" array");
  std::map<std::string, std::pair<std::string, double>> given;
  for (std::size_t k = 0; k < j["coefficients"].size(); ++k) {
    const auto& c = j["coefficients"][k];
    const std::string where = path + ": coefficients[" + std::to_string(k) + "]";
    if (!c.is_object() || !c.contains("name") || !c["name"].is_string() || !c.contains("unit") ||
        !c["unit"].is_string() || !c.contains("truth") || !c["truth"].is_number())
      throw InputError(where + ": needs \"name\", \"unit\" (strings) and \"truth\" (a number)");
    const std::string name = c["name"];
    if (given.count(name)) throw InputError(where + ": " + name + " given twice");
    given[name] = {c["unit"].get<std::string>(), c["truth"].get<double>()};
  }
  std::vector<model::EngineeringValue> values = model::engineering_values(model::CoefficientSet::ideal(nominal));
  for (auto& v : values) {
    const auto it = given.find(v.name);
    if (it == given.end()) throw InputError(path + ": coefficient " + v.name + " is missing");
    if (it->second.first != v.unit)
      throw InputError(path + ": " + v.name + " is in " + it->second.first + ", expected " + v.unit);
    v.value = it->second.second;
    given.erase(it);
  }
  if (!given.empty()) throw InputError(path + ": unknown coefficient " + given.begin()->first);
  check_describes_a_probe(path, values);
  const model::CoefficientSet c = model::from_engineering_values(values, nominal);
  if (!c.accel.bias.allFinite() || !c.accel.scale.allFinite() || !c.gyro.bias.allFinite() ||
      !c.gyro.scale.allFinite() || !c.gyro.g_sensitivity.allFinite())
    throw InputError(path + ": a coefficient is too large: it overflows a double once in SI units");
  return c;
}

std::optional<TruthTemperatureModel> load_truth_temperature_model(const std::string& path) {
  const nlohmann::json j = read_truth_json(path);
  if (!j.is_object() || !j.contains("temperature_model")) return std::nullopt;
  const nlohmann::json& m = j["temperature_model"];
  if (!m.is_object() || !m.contains("reference_temperature_degC") || !m["reference_temperature_degC"].is_number() ||
      !std::isfinite(m["reference_temperature_degC"].get<double>()) || !m.contains("terms") || !m["terms"].is_array())
    throw InputError(path + ": temperature_model needs \"reference_temperature_degC\" (a finite number) and a \"terms\" array");
  TruthTemperatureModel out;
  out.reference_degc = m["reference_temperature_degC"].get<double>();
  for (std::size_t k = 0; k < m["terms"].size(); ++k) {
    const auto& t = m["terms"][k];
    const std::string where = path + ": temperature_model.terms[" + std::to_string(k) + "]";
    if (!t.is_object() || !t.contains("name") || !t["name"].is_string() || !t.contains("unit") || !t["unit"].is_string() ||
        !t.contains("truth") || !t["truth"].is_number())
      throw InputError(where + ": needs \"name\", \"unit\" (strings) and \"truth\" (a number)");
    const std::string name = t["name"];
    const std::optional<model::TemperatureTermName> named = model::parse_temperature_term_name(name);
    if (!named) throw InputError(where + ": '" + name + "' is not a term NAME.tcK of a coefficient with K = 1, 2 or 3");
    const std::string unit = model::temperature_term_unit(named->coefficient, named->power);
    if (t["unit"].get<std::string>() != unit)
      throw InputError(where + ": " + name + " is in " + t["unit"].get<std::string>() + ", expected " + unit);
    if (!std::isfinite(t["truth"].get<double>())) throw InputError(where + ": " + name + " is not finite");
    if (!out.terms.emplace(name, t["truth"].get<double>()).second) throw InputError(where + ": " + name + " given twice");
  }
  return out;
}

}  // namespace fogcal::bench
