#include "fogcal/model/earth.hpp"

#include <cmath>

namespace fogcal::model {

Eigen::Vector3d earth_rate_ned(double latitude) {
  return {kEarthRate * std::cos(latitude), 0.0, -kEarthRate * std::sin(latitude)};
}

double normal_gravity(double latitude, double height) {
  // WGS-84 defining and derived constants (NIMA TR8350.2, 3rd ed., tables 3.1-3.3).
  constexpr double a = 6378137.0;                 // semi-major axis, m
  constexpr double f = 1.0 / 298.257223563;       // flattening
  constexpr double b = a * (1.0 - f);             // semi-minor axis, m
  constexpr double gamma_e = 9.7803253359;        // normal gravity at the equator, m/s²
  constexpr double gamma_p = 9.8321849378;        // normal gravity at the poles, m/s²
  constexpr double e2 = 6.69437999014e-3;         // first eccentricity squared
  constexpr double m = 0.00344978650684;          // ω²a²b/GM
  const double s2 = std::sin(latitude) * std::sin(latitude);
  // Somigliana: γ = (a γe cos²φ + b γp sin²φ) / sqrt(a² cos²φ + b² sin²φ) = γe (1 + k sin²φ)/sqrt(1 − e² sin²φ)
  const double k = (b * gamma_p - a * gamma_e) / (a * gamma_e);
  const double gamma0 = gamma_e * (1.0 + k * s2) / std::sqrt(1.0 - e2 * s2);
  // Free-air correction to second order in h (TR8350.2 eq. 4-3).
  const double h = height;
  return gamma0 * (1.0 - 2.0 / a * (1.0 + f + m - 2.0 * f * s2) * h + 3.0 / (a * a) * h * h);
}

double Site::gravity() const {
  return surveyed_gravity ? *surveyed_gravity : normal_gravity(latitude, height);
}

Eigen::Vector3d Site::specific_force_ned() const { return {0.0, 0.0, -gravity()}; }

}  // namespace fogcal::model
