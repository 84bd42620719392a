#include "fogcal/model/coefficient_layout.hpp"

namespace fogcal::model {

std::string ParameterBlock::element_name(int k) const {
  static constexpr char kAxis[3] = {'x', 'y', 'z'};
  const std::string head = std::string(prefix) + ".";
  switch (shape) {
    case BlockShape::Single: return head + std::string(quantity);
    case BlockShape::PerAxis: return head + kAxis[k] + "." + std::string(quantity);
    case BlockShape::OffDiagonal: {
      const int a = k / 2, b = k % 2 < a ? k % 2 : k % 2 + 1;  // skip the diagonal
      return head + kAxis[a] + "." + std::string(quantity) + "_" + kAxis[b];
    }
    case BlockShape::Matrix: return head + kAxis[k / 3] + "." + std::string(quantity) + "_" + kAxis[k % 3];
  }
  return head;
}

std::vector<std::string> element_names(std::span<const ParameterBlock> blocks) {
  std::vector<std::string> out;
  for (const ParameterBlock& b : blocks)
    for (int k = 0; k < b.size(); ++k) out.push_back(b.element_name(k));
  return out;
}

}  // namespace fogcal::model
