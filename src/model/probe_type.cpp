#include "fogcal/model/probe_type.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <limits>

namespace fogcal::model {

std::string to_string(ChannelAxis a) {
  return std::string(a.sign < 0 ? "-" : "+") + "xyz"[a.axis];
}

std::optional<ChannelAxis> parse_channel_axis(std::string_view text) {
  ChannelAxis a;
  if (!text.empty() && (text.front() == '+' || text.front() == '-')) {
    a.sign = text.front() == '-' ? -1 : +1;
    text.remove_prefix(1);
  }
  if (text.size() != 1) return std::nullopt;
  const char c = static_cast<char>(std::tolower(static_cast<unsigned char>(text.front())));
  if (c < 'x' || c > 'z') return std::nullopt;
  a.axis = c - 'x';
  return a;
}

bool ChannelSet::is_permutation() const {
  std::array<int, 3> seen{};
  for (const ChannelAxis& a : axis) {
    if (a.axis < 0 || a.axis > 2 || (a.sign != 1 && a.sign != -1)) return false;
    ++seen[static_cast<std::size_t>(a.axis)];
  }
  return seen == std::array<int, 3>{1, 1, 1};
}

int ChannelSet::channel_of(int a) const {
  for (int c = 0; c < 3; ++c)
    if (axis[static_cast<std::size_t>(c)].axis == a) return c;
  return -1;
}

Eigen::Vector3d ChannelSet::per_axis() const {
  Eigen::Vector3d v = Eigen::Vector3d::Zero();
  for (std::size_t c = 0; c < 3; ++c) v[axis[c].axis] = counts_per_unit[c];
  return v;
}

std::int16_t ProbeType::temperature_raw(double degc) const {
  const double raw = std::round((degc - temperature_offset_degc) / temperature_degc_per_count);
  if (!(raw > std::numeric_limits<std::int16_t>::min())) return std::numeric_limits<std::int16_t>::min();
  if (raw >= std::numeric_limits<std::int16_t>::max()) return std::numeric_limits<std::int16_t>::max();
  return static_cast<std::int16_t>(raw);
}

}  // namespace fogcal::model
