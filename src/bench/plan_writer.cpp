#include "fogcal/bench/plan_writer.hpp"

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <sstream>

#include "fogcal/model/units.hpp"

namespace fogcal::bench {

namespace {

// Shortest text that reads back to the same double (TOML floats are IEEE doubles), always a float.
std::string number(double v) {
  std::array<char, 64> b{};
  const auto r = std::to_chars(b.data(), b.data() + b.size(), v);
  std::string s(b.data(), r.ptr);
  if (s.find_first_of(".eEn") == std::string::npos) s += ".0";  // n: nan and inf are not written (checked upstream)
  return s;
}

std::string quoted(const std::string& s) {
  std::string out = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') out += '\\';
    out += c;
  }
  return out + "\"";
}

// Degrees from radians, rid of the rounding of the conversion (90° stays "90.0").
std::string degrees(double rad) { return number(std::round(rad / units::kDeg * 1e9) / 1e9); }

}  // namespace

std::string plan_toml(const calib::PlanDesign& d, const std::vector<std::string>& comment) {
  std::ostringstream o;
  for (const std::string& line : comment) o << "# " << line << "\n";
  o << "# Format: docs/plan-format.md.\n";
  o << "[plan]\n";
  o << "name = " << quoted(d.name) << "\n";
  if (!d.description.empty()) o << "description = " << quoted(d.description) << "\n";
  o << "sample_rate_hz = " << number(d.sample_rate) << "\n";
  o << "dwell_frames = " << (d.positions.empty() ? 1 : d.positions.front().dwell_frames) << "\n";
  const bool turns = std::any_of(d.positions.begin(), d.positions.end(), [](const calib::PositionDesign& p) { return p.turns; });
  if (turns) {
    o << "\n[turns]\n";
    o << "rate_deg_per_s = " << degrees(d.turns.rate) << "\n";
    o << "accel_deg_per_s2 = " << degrees(d.turns.accel) << "\n";
    o << "settle_s = " << number(d.turns.settle) << "\n";
    o << "margin_frames = " << d.turns.margin_frames << "\n";
  }
  for (const calib::PositionDesign& p : d.positions) {
    o << "\n[[position]]\n";
    o << "up = " << quoted(model::to_string(p.up)) << "\n";
    o << "headings_deg = [";
    for (std::size_t i = 0; i < p.headings.size(); ++i) o << (i ? ", " : "") << degrees(p.headings[i]);
    o << "]\n";
    if (p.turns) o << "turns = true\n";
    o << "dwell_frames = " << p.dwell_frames << "\n";
    o << "settle_s = " << number(p.settle) << "\n";
  }
  return o.str();
}

}  // namespace fogcal::bench
