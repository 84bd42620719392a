#include "fogcal/bench/truth_file.hpp"

#include <fstream>
#include <map>
#include <nlohmann/json.hpp>

#include "fogcal/bench/input_error.hpp"

namespace fogcal::bench {

model::CoefficientSet load_truth_coefficients(const std::string& path, const model::NominalScales& nominal) {
  std::ifstream in(path);
  if (!in) throw InputError(path + ": cannot open truth file");
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(in);
  } catch (const nlohmann::json::parse_error& e) {
    throw InputError(path + ": not valid JSON at byte " + std::to_string(e.byte));
  }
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
  return model::from_engineering_values(values, nominal);
}

}  // namespace fogcal::bench
