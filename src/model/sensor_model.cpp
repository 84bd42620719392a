#include "fogcal/model/sensor_model.hpp"

#include <Eigen/LU>
#include <cmath>
#include <stdexcept>

namespace fogcal::model {

template <>
BodyMotion CoefficientSet::motion(const CountRates& r) const {
  BodyMotion m;
  m.specific_force = accel.scale_matrix().lu().solve(r.accel - accel.bias);
  const Eigen::Vector3d per_rad = r.gyro.cwiseQuotient(gyro.scale);  // rad/s along each gyro axis
  m.rate = gyro.axes.lu().solve(per_rad - gyro.bias - gyro.g_sensitivity * m.specific_force);
  return m;
}

namespace {

// The misalignment block of unit rows `axes` (the inverse of axes_from_misalignments).
void misalignments_of(const Eigen::Matrix3d& axes, double* arcsec) {
  int n = 0;
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b)
      if (a != b) arcsec[n++] = std::asin(axes(a, b)) / units::kArcsec;
}

}  // namespace

std::array<double, kCoefficientCount> coefficient_values(const CoefficientSet& c) {
  namespace b = coefficient_blocks;
  using namespace units;
  std::array<double, kCoefficientCount> v{};
  for (int j = 0; j < 3; ++j) {
    v[b::kAccelBias.offset + j] = c.accel.bias[j] / c.accel.scale[j] / kMicroG;
    v[b::kAccelScaleError.offset + j] = (c.accel.scale[j] / c.nominal.accel[j] - 1.0) / kPpm;
    v[b::kGyroBias.offset + j] = c.gyro.bias[j] / kDegPerHour;
    v[b::kGyroScaleError.offset + j] = (c.gyro.scale[j] / c.nominal.gyro[j] - 1.0) / kPpm;
  }
  misalignments_of(c.accel.axes, v.data() + b::kAccelMisalignment.offset);
  misalignments_of(c.gyro.axes, v.data() + b::kGyroMisalignment.offset);
  for (int i = 0; i < 3; ++i)
    for (int k = 0; k < 3; ++k)
      v[b::kGyroGSensitivity.offset + 3 * i + k] = c.gyro.g_sensitivity(i, k) * kStandardGravity / kDegPerHour;
  return v;
}

std::vector<EngineeringValue> engineering_values(const CoefficientSet& c) {
  const std::array<double, kCoefficientCount> v = coefficient_values(c);
  std::vector<EngineeringValue> out;
  out.reserve(kCoefficientCount);
  for (const ParameterBlock& block : coefficient_blocks::kAll)
    for (int k = 0; k < block.size(); ++k)
      out.push_back({block.element_name(k), std::string(block.unit), v[static_cast<std::size_t>(block.offset + k)]});
  return out;
}

CoefficientSet from_engineering_values(const std::vector<EngineeringValue>& v, const NominalScales& nominal) {
  if (v.size() != kCoefficientCount)
    throw std::invalid_argument("from_engineering_values: expected " + std::to_string(kCoefficientCount) +
                                " values, got " + std::to_string(v.size()));
  std::array<double, kCoefficientCount> values{};
  for (const ParameterBlock& block : coefficient_blocks::kAll)
    for (int k = 0; k < block.size(); ++k) {
      const auto i = static_cast<std::size_t>(block.offset + k);
      const std::string name = block.element_name(k);
      if (v[i].name != name)
        throw std::invalid_argument("from_engineering_values: value " + std::to_string(i) + " is " + v[i].name +
                                    ", expected " + name);
      if (v[i].unit != block.unit)
        throw std::invalid_argument("from_engineering_values: " + v[i].name + " is in " + v[i].unit + ", expected " +
                                    std::string(block.unit));
      values[i] = v[i].value;
    }
  return coefficients_from_values(values.data(), nominal);
}

}  // namespace fogcal::model
