#include "fogcal/model/sensor_model.hpp"

#include <Eigen/LU>
#include <cmath>
#include <stdexcept>

#include "fogcal/model/units.hpp"

namespace fogcal::model {

CountRates CoefficientSet::count_rates(const BodyMotion& m) const {
  CountRates r;
  r.accel = accel.bias + accel.scale_matrix() * m.specific_force;
  r.gyro = gyro.scale.cwiseProduct(gyro.bias + gyro.g_sensitivity * m.specific_force +
                                   gyro.axes * m.rate);
  return r;
}

BodyMotion CoefficientSet::motion(const CountRates& r) const {
  BodyMotion m;
  m.specific_force = accel.scale_matrix().lu().solve(r.accel - accel.bias);
  const Eigen::Vector3d per_rad = r.gyro.cwiseQuotient(gyro.scale);  // rad/s along each gyro axis
  m.rate = gyro.axes.lu().solve(per_rad - gyro.bias - gyro.g_sensitivity * m.specific_force);
  return m;
}

CoefficientSet CoefficientSet::ideal(const NominalScales& nominal) {
  CoefficientSet c;
  c.nominal = nominal;
  c.accel.scale = Eigen::Vector3d::Constant(nominal.accel);
  c.gyro.scale = Eigen::Vector3d::Constant(nominal.gyro);
  return c;
}

namespace {

constexpr const char* kAxis[3] = {"x", "y", "z"};

void push(std::vector<EngineeringValue>& out, std::string name, const char* unit, double v) {
  out.push_back({std::move(name), unit, v});
}

void push_misalignments(std::vector<EngineeringValue>& out, const char* sensor,
                        const Eigen::Matrix3d& axes) {
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b)
      if (a != b)
        push(out, std::string(sensor) + "." + kAxis[a] + ".misalign_" + kAxis[b], "arcsec",
             std::asin(axes(a, b)) / units::kArcsec);
}

}  // namespace

std::vector<EngineeringValue> engineering_values(const CoefficientSet& c) {
  using namespace units;
  std::vector<EngineeringValue> out;
  out.reserve(33);
  for (int j = 0; j < 3; ++j)
    push(out, std::string("accel.") + kAxis[j] + ".bias", "ug",
         c.accel.bias[j] / c.accel.scale[j] / kMicroG);
  for (int j = 0; j < 3; ++j)
    push(out, std::string("accel.") + kAxis[j] + ".scale_error", "ppm",
         (c.accel.scale[j] / c.nominal.accel - 1.0) / kPpm);
  push_misalignments(out, "accel", c.accel.axes);
  for (int i = 0; i < 3; ++i)
    push(out, std::string("gyro.") + kAxis[i] + ".bias", "deg_per_h", c.gyro.bias[i] / kDegPerHour);
  for (int i = 0; i < 3; ++i)
    for (int k = 0; k < 3; ++k)
      push(out, std::string("gyro.") + kAxis[i] + ".g_sens_" + kAxis[k], "deg_per_h_per_g",
           c.gyro.g_sensitivity(i, k) * kStandardGravity / kDegPerHour);
  for (int i = 0; i < 3; ++i)
    push(out, std::string("gyro.") + kAxis[i] + ".scale_error", "ppm",
         (c.gyro.scale[i] / c.nominal.gyro - 1.0) / kPpm);
  push_misalignments(out, "gyro", c.gyro.axes);
  return out;
}

CoefficientSet from_engineering_values(const std::vector<EngineeringValue>& v,
                                       const NominalScales& nominal) {
  using namespace units;
  if (v.size() != 33) throw std::invalid_argument("from_engineering_values: expected 33 values");
  CoefficientSet c = CoefficientSet::ideal(nominal);
  std::size_t n = 0;
  auto next = [&](const char* unit) {
    if (v[n].unit != unit)
      throw std::invalid_argument("from_engineering_values: " + v[n].name + " is in " + v[n].unit +
                                  ", expected " + unit);
    return v[n++].value;
  };
  auto read_axes = [&](Eigen::Matrix3d& axes) {
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b)
        if (a != b) axes(a, b) = std::sin(next("arcsec") * kArcsec);
    for (int a = 0; a < 3; ++a) {
      double off = 0.0;
      for (int b = 0; b < 3; ++b)
        if (a != b) off += axes(a, b) * axes(a, b);
      axes(a, a) = std::sqrt(1.0 - off);
    }
  };
  Eigen::Vector3d accel_bias_ug;
  for (int j = 0; j < 3; ++j) accel_bias_ug[j] = next("ug");
  for (int j = 0; j < 3; ++j) c.accel.scale[j] = nominal.accel * (1.0 + next("ppm") * kPpm);
  for (int j = 0; j < 3; ++j) c.accel.bias[j] = accel_bias_ug[j] * kMicroG * c.accel.scale[j];
  read_axes(c.accel.axes);
  for (int i = 0; i < 3; ++i) c.gyro.bias[i] = next("deg_per_h") * kDegPerHour;
  for (int i = 0; i < 3; ++i)
    for (int k = 0; k < 3; ++k)
      c.gyro.g_sensitivity(i, k) = next("deg_per_h_per_g") * kDegPerHour / kStandardGravity;
  for (int i = 0; i < 3; ++i) c.gyro.scale[i] = nominal.gyro * (1.0 + next("ppm") * kPpm);
  read_axes(c.gyro.axes);
  return c;
}

}  // namespace fogcal::model
