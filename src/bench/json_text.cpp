#include "fogcal/bench/json_text.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace fogcal::bench::json_text {

namespace {

void number(std::string& out, double v) {
  if (!std::isfinite(v)) {
    out += "null";
    return;
  }
  if (v == 0.0) v = 0.0;  // −0 → 0
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  out += buf;
}

bool scalar(const nlohmann::json& j) { return !j.is_object() && !j.is_array(); }

void write(std::string& out, const nlohmann::json& j, int indent, int depth) {
  const auto newline = [&](int d) {
    if (indent < 0) return;
    out += '\n';
    out.append(static_cast<std::size_t>(indent * d), ' ');
  };
  switch (j.type()) {
    case nlohmann::json::value_t::object: {
      if (j.empty()) {
        out += "{}";
        return;
      }
      out += '{';
      bool first = true;
      for (const auto& [key, value] : j.items()) {
        if (!first) out += ',';
        first = false;
        newline(depth + 1);
        out += nlohmann::json(key).dump();
        out += indent < 0 ? ":" : ": ";
        write(out, value, indent, depth + 1);
      }
      newline(depth);
      out += '}';
      return;
    }
    case nlohmann::json::value_t::array: {
      if (j.empty()) {
        out += "[]";
        return;
      }
      const bool flat = indent < 0 || std::all_of(j.begin(), j.end(), scalar);
      out += '[';
      bool first = true;
      for (const auto& value : j) {
        if (!first) out += indent < 0 ? "," : (flat ? ", " : ",");
        first = false;
        if (!flat) newline(depth + 1);
        write(out, value, indent, depth + 1);
      }
      if (!flat) newline(depth);
      out += ']';
      return;
    }
    case nlohmann::json::value_t::number_float:
      number(out, j.get<double>());
      return;
    default:  // null, boolean, string, integers: nlohmann's own text
      out += j.dump();
      return;
  }
}

}  // namespace

nlohmann::json array(const Eigen::VectorXd& v) {
  nlohmann::json a = nlohmann::json::array();
  for (Eigen::Index i = 0; i < v.size(); ++i) a.push_back(v[i]);
  return a;
}

nlohmann::json rows(const Eigen::MatrixXd& m) {
  nlohmann::json out = nlohmann::json::array();
  for (Eigen::Index r = 0; r < m.rows(); ++r) out.push_back(array(m.row(r).transpose()));
  return out;
}

std::string canonical(const nlohmann::json& j) {
  std::string out;
  write(out, j, -1, 0);
  return out;
}

std::string pretty(const nlohmann::json& j) {
  std::string out;
  write(out, j, 2, 0);
  out += '\n';
  return out;
}

}  // namespace fogcal::bench::json_text
