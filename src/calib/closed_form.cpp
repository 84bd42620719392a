#include "fogcal/calib/closed_form.hpp"

#include <array>
#include <cmath>
#include <iomanip>
#include <numbers>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace fogcal::calib {

using model::UpAxis;

namespace {

std::string degrees(double rad) {
  std::ostringstream s;
  s << std::setprecision(10) << rad * 180.0 / std::numbers::pi;
  return s.str();
}

/// Eq 31 averages a position's points over its headings so that the horizontal earth rate (and
/// the stand's tilt) cancel: the headings must be distinct (mod 360°) and spread evenly enough
/// that their unit vectors sum to zero, as four 90° apart do. Three of those four, or one heading
/// twice, leave a bias in the average (58″ of misalignment error for a missing 270°).
void check_headings(const std::vector<StaticPoint>& points, UpAxis up) {
  std::vector<double> headings;
  for (const StaticPoint& p : points)
    if (p.up == up) headings.push_back(p.heading);
  const std::string where = "closed form: " + model::to_string(up) + " up";
  double c = 0.0, s = 0.0;
  for (std::size_t i = 0; i < headings.size(); ++i) {
    c += std::cos(headings[i]);
    s += std::sin(headings[i]);
    for (std::size_t j = 0; j < i; ++j) {
      const double d = std::remainder(headings[i] - headings[j], 2.0 * std::numbers::pi);
      if (std::abs(d) < 1e-9)
        throw std::invalid_argument(where + " has the heading " + degrees(headings[i]) + "° twice (points " +
                                    std::to_string(j + 1) + " and " + std::to_string(i + 1) +
                                    " of the position): eq 31 needs each heading once");
    }
  }
  if (std::hypot(c, s) > 1e-6 * static_cast<double>(headings.size())) {
    std::string list;
    for (double h : headings) list += (list.empty() ? "" : ", ") + degrees(h);
    throw std::invalid_argument(where + " has the headings " + list + "°, which do not cancel the horizontal earth "
                                "rate (eq 31 needs headings evenly spread round the circle, e.g. 0, 90, 180, 270°)");
  }
}

}  // namespace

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
    check_headings(obs.points, static_cast<UpAxis>(k));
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
