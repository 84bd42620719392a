#pragma once
// Earth model: rotation rate, earth-rate vector in NED, WGS-84 normal gravity.

#include <Eigen/Core>
#include <optional>

namespace fogcal::model {

/// WGS-84 earth rotation rate, rad/s.
inline constexpr double kEarthRate = 7.2921150e-5;

/// Earth-rate vector in the local NED frame at geodetic latitude `latitude` (rad):
/// Ω·(cos L, 0, −sin L).
Eigen::Vector3d earth_rate_ned(double latitude);

/// WGS-84 normal gravity (m/s²) at geodetic latitude (rad) and ellipsoidal height (m):
/// Somigliana's closed formula on the ellipsoid with the second-order free-air correction.
double normal_gravity(double latitude, double height);

/// Where the bench stands. g is the normal gravity unless a surveyed value is given.
struct Site {
  double latitude = 0.0;                  // rad, geodetic, north positive
  double height = 0.0;                    // m above the ellipsoid
  std::optional<double> surveyed_gravity; // m/s², overrides the normal gravity

  double gravity() const;
  /// Specific force sensed at rest, in NED: (0, 0, −g).
  Eigen::Vector3d specific_force_ned() const;
  Eigen::Vector3d earth_rate() const { return earth_rate_ned(latitude); }
};

}  // namespace fogcal::model
