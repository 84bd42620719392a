#include "fogcal/calib/closed_form.hpp"

#include <array>
#include <cmath>
#include <stdexcept>
#include <string>

namespace fogcal::calib {

using model::UpAxis;

model::CoefficientSet solve_closed_form(const Observations& obs) {
  const double g = obs.site.gravity();
  const double vertical_earth_rate = model::kEarthRate * std::sin(obs.site.latitude);  // along "up"

  // eq 31: average the points of each of the six positions.
  std::array<Eigen::Vector3d, 6> accel_mean, gyro_mean;
  std::array<int, 6> count{};
  for (auto& v : accel_mean) v.setZero();
  for (auto& v : gyro_mean) v.setZero();
  for (const StaticPoint& p : obs.points) {
    const int k = static_cast<int>(p.up);
    accel_mean[k] += p.accel_rate;
    gyro_mean[k] += p.gyro_rate;
    ++count[k];
  }
  for (int k = 0; k < 6; ++k) {
    if (count[k] == 0)
      throw std::invalid_argument("closed form: no static point with " + model::to_string(static_cast<UpAxis>(k)) +
                                  " up (the six positions are all needed)");
    accel_mean[k] /= count[k];
    gyro_mean[k] /= count[k];
  }
  auto up = [](int axis, int sign) { return static_cast<int>(axis + (sign > 0 ? 0 : 3)); };

  model::CoefficientSet c = model::CoefficientSet::ideal(obs.nominal);

  // eqs 45-48: accelerometers. Column k of the scale matrix from the ±k pair, bias from all six.
  Eigen::Matrix3d accel_matrix;
  Eigen::Vector3d accel_bias = Eigen::Vector3d::Zero();
  for (int k = 0; k < 3; ++k) {
    accel_matrix.col(k) = (accel_mean[up(k, +1)] - accel_mean[up(k, -1)]) / (2.0 * g);
    accel_bias += accel_mean[up(k, +1)] + accel_mean[up(k, -1)];
  }
  c.accel.bias = accel_bias / 6.0;
  c.accel.scale = accel_matrix.rowwise().norm();
  c.accel.axes = c.accel.scale.cwiseInverse().asDiagonal() * accel_matrix;

  // eqs 49-51: gyro scale vectors from opposite turns. A positive azimuth turn rotates the body
  // about its down-pointing table axis, i.e. by −angle about the up axis u: N = −S_g·u·angle + ...
  // With as many + as − turns of equal windows, bias and earth rate cancel in Σ sign(angle)·N.
  Eigen::Matrix3d gyro_matrix;
  for (int k = 0; k < 3; ++k) {
    Eigen::Vector3d weighted = Eigen::Vector3d::Zero();
    double angle_sum = 0.0;
    int plus = 0, minus = 0;
    for (const RateTurn& t : obs.turns) {
      if (model::axis_index(t.up) != k) continue;
      const double s = t.angle > 0.0 ? 1.0 : -1.0;
      (s > 0 ? plus : minus)++;
      weighted += s * model::axis_sign(t.up) * t.gyro_counts;
      angle_sum += std::abs(t.angle);
    }
    const std::string axis_name(1, "XYZ"[k]);
    if (plus == 0 || minus == 0)
      throw std::invalid_argument("closed form: no pair of opposite rate turns with the " + axis_name +
                                  " axis vertical (eq 49 needs a +360° and a −360° turn)");
    if (plus != minus)
      throw std::invalid_argument("closed form: " + std::to_string(plus) + " positive but " + std::to_string(minus) +
                                  " negative turns with the " + axis_name +
                                  " axis vertical; bias cancels only for equal numbers");
    gyro_matrix.col(k) = -weighted / angle_sum;
  }
  c.gyro.scale = gyro_matrix.rowwise().norm();
  c.gyro.axes = c.gyro.scale.cwiseInverse().asDiagonal() * gyro_matrix;

  // eqs 53-58: per gyro, F'(p) = F(p)/K − Ω sin L · (c_i · u_p); bias = mean, D = (F'(+k) − F'(−k))/(2g).
  for (int i = 0; i < 3; ++i) {
    std::array<double, 6> f{};
    for (int p = 0; p < 6; ++p) {
      const Eigen::Vector3d u = model::up_vector(static_cast<UpAxis>(p));
      f[p] = gyro_mean[p][i] / c.gyro.scale[i] - vertical_earth_rate * c.gyro.axes.row(i).dot(u);
    }
    double sum = 0.0;
    for (double v : f) sum += v;
    c.gyro.bias[i] = sum / 6.0;
    for (int k = 0; k < 3; ++k) c.gyro.g_sensitivity(i, k) = (f[up(k, +1)] - f[up(k, -1)]) / (2.0 * g);
  }
  return c;
}

}  // namespace fogcal::calib
