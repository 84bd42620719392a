#include "fogcal/model/positions.hpp"

namespace fogcal::model {

int axis_index(UpAxis up) { return static_cast<int>(up) % 3; }
int axis_sign(UpAxis up) { return static_cast<int>(up) < 3 ? 1 : -1; }

Eigen::Vector3d up_vector(UpAxis up) {
  Eigen::Vector3d v = Eigen::Vector3d::Zero();
  v[axis_index(up)] = axis_sign(up);
  return v;
}

std::string to_string(UpAxis up) {
  return std::string(axis_sign(up) > 0 ? "+" : "-") + "XYZ"[axis_index(up)];
}

std::optional<UpAxis> parse_up_axis(std::string_view t) {
  if (t.size() != 2 || (t[0] != '+' && t[0] != '-')) return std::nullopt;
  int index;
  switch (t[1]) {
    case 'X': case 'x': index = 0; break;
    case 'Y': case 'y': index = 1; break;
    case 'Z': case 'z': index = 2; break;
    default: return std::nullopt;
  }
  return static_cast<UpAxis>(index + (t[0] == '-' ? 3 : 0));
}

}  // namespace fogcal::model
