#include "probe_type_json.hpp"

#include <cmath>
#include <stdexcept>

namespace fogcal::bench {

namespace {

double positive(const nlohmann::json& j, const char* what) {
  if (!j.is_number()) throw std::runtime_error(std::string(what) + ": not a number");
  const double v = j.get<double>();
  if (!std::isfinite(v) || !(v > 0.0)) throw std::runtime_error(std::string(what) + ": not a positive number");
  return v;
}

nlohmann::json channels_json(const model::ChannelSet& set) {
  nlohmann::json axes = nlohmann::json::array();
  for (const model::ChannelAxis& a : set.axis) axes.push_back(model::to_string(a));
  return {{"counts_per_unit", set.counts_per_unit}, {"channels", axes}};
}

model::ChannelSet channels_from_json(const nlohmann::json& j, const char* what) {
  model::ChannelSet set;
  const nlohmann::json& scales = j.at("counts_per_unit");
  const nlohmann::json& axes = j.at("channels");
  if (!scales.is_array() || scales.size() != 3 || !axes.is_array() || axes.size() != 3)
    throw std::runtime_error(std::string(what) + ": not three channels");
  for (std::size_t c = 0; c < 3; ++c) {
    set.counts_per_unit[c] = positive(scales[c], what);
    const auto a = axes[c].is_string() ? model::parse_channel_axis(axes[c].get<std::string>()) : std::nullopt;
    if (!a) throw std::runtime_error(std::string(what) + ": channel " + std::to_string(c) + " maps to no probe axis");
    set.axis[c] = *a;
  }
  if (!set.is_permutation()) throw std::runtime_error(std::string(what) + ": a probe axis carried by two channels");
  return set;
}

}  // namespace

nlohmann::json per_axis_json(const Eigen::Vector3d& v) {
  if (v[0] == v[1] && v[1] == v[2]) return v[0];
  return nlohmann::json::array({v[0], v[1], v[2]});
}

Eigen::Vector3d per_axis_from_json(const nlohmann::json& j) {
  if (j.is_number()) return Eigen::Vector3d::Constant(positive(j, "nominal scale"));
  if (!j.is_array() || j.size() != 3) throw std::runtime_error("nominal scale: neither a number nor an array of 3");
  return {positive(j[0], "nominal scale"), positive(j[1], "nominal scale"), positive(j[2], "nominal scale")};
}

nlohmann::json probe_type_json(const model::ProbeType& type) {
  return {{"accel", channels_json(type.accel)},
          {"gyro", channels_json(type.gyro)},
          {"temperature_degc_per_count", type.temperature_degc_per_count},
          {"temperature_offset_degc", type.temperature_offset_degc}};
}

model::ProbeType probe_type_from_json(const nlohmann::json& j) {
  if (!j.is_object()) throw std::runtime_error("probe type: not an object");
  model::ProbeType t;
  t.accel = channels_from_json(j.at("accel"), "probe type accel");
  t.gyro = channels_from_json(j.at("gyro"), "probe type gyro");
  const nlohmann::json& k = j.at("temperature_degc_per_count");
  const nlohmann::json& o = j.at("temperature_offset_degc");
  if (!k.is_number() || !o.is_number()) throw std::runtime_error("probe type: temperature scale not a number");
  t.temperature_degc_per_count = k.get<double>();
  t.temperature_offset_degc = o.get<double>();
  if (!std::isfinite(t.temperature_degc_per_count) || t.temperature_degc_per_count == 0.0 || !std::isfinite(t.temperature_offset_degc))
    throw std::runtime_error("probe type: temperature scale zero or not finite");
  return t;
}

}  // namespace fogcal::bench
