#pragma once
// Verification of a calibration at stations of a 3-axis stand (docs/verification.md): the tool's
// attitude measured from a station's mean count rates with the calibrated coefficients, against
// the attitude the stand gives it (its encoders, with the stand tilt and north offset the
// calibration found); the error's expanded uncertainty U (k = 2) propagated from the
// calibration's joint covariance and the station's own noise; and the two verdicts.

#include <Eigen/Core>
#include <array>
#include <optional>
#include <string>
#include <vector>

#include "fogcal/calib/observations.hpp"
#include "fogcal/model/coefficient_layout.hpp"
#include "fogcal/model/sensor_model.hpp"

namespace fogcal::calib {

/// What the calibration found, with the joint covariance of all of it: the 33 coefficients
/// (engineering values, model::engineering_values order and units), then the stand's north offset
/// [deg] and tilt components north and east [arcmin] — the first 36 parameters of the full fit
/// (and of a coefficient file's `correlation`), in their units.
struct CalibrationKnowledge {
  static constexpr int kParameters = model::kCoefficientCount + 3;
  model::NominalScales nominal;
  Eigen::Matrix<double, kParameters, 1> values = Eigen::Matrix<double, kParameters, 1>::Zero();
  Eigen::Matrix<double, kParameters, kParameters> covariance = Eigen::Matrix<double, kParameters, kParameters>::Zero();

  model::CoefficientSet coefficients() const;
  double north_offset() const;  // rad
  double tilt_north() const;    // rad
  double tilt_east() const;     // rad
};

/// The angles verification compares, rad (docs/conventions.md §Tool angles).
struct ToolAngles {
  double inclination = 0.0;
  double azimuth = 0.0;
  double toolface = 0.0;       // high-side
  double gyro_toolface = 0.0;  // A + T
};
enum class Angle { Inclination = 0, Azimuth = 1, Toolface = 2, GyroToolface = 3 };
inline constexpr std::array<Angle, 4> kAngles = {Angle::Inclination, Angle::Azimuth, Angle::Toolface, Angle::GyroToolface};
const char* to_string(Angle angle);  // "inclination", "azimuth", "toolface", "gyro_toolface"
double& angle_of(ToolAngles& a, Angle which);
double angle_of(const ToolAngles& a, Angle which);

/// The tool's true attitude on a 3-axis stand: C_b^n = Tilt · Rz(α0 + a) · Ry(i) · Rz(t), Tilt
/// the rotation by the vector (tilt_north, tilt_east, 0) (docs/model.md §Stand geometry).
ToolAngles stand_attitude(const StandAngles& encoder, double north_offset, double tilt_north, double tilt_east);

/// The attitude measured from mean count rates (counts/s): the inverse sensor model with `c`
/// (model::CoefficientSet::motion), then model::survey_from_sensors.
ToolAngles measured_attitude(const model::CoefficientSet& c, const Eigen::Vector3d& accel_rate,
                             const Eigen::Vector3d& gyro_rate);

/// The tolerances of the two verdicts, rad, and where an angle is judged (docs/verification.md
/// §Judging): the paper's specification (inclination ±0.15°; azimuth ±1.5° where the set
/// inclination is above 3°) and our target (±0.02°, ±0.3°, and every normalised error consistent
/// with its U).
struct Tolerances {
  double spec_inclination, spec_azimuth, target_inclination, target_azimuth;
  double azimuth_judged_above;   // set inclination above which azimuth is judged (3°)
  double near_vertical;          // set inclination below which (or above π less which) azimuth and
                                 // toolface are not defined and the gyro toolface is reported (1°)
  static Tolerances defaults();
};

/// One station's input.
struct StationInput {
  StandAngles set;               // the plan's stand angles
  StandAngles encoder;           // the stand's encoders during the window
  Eigen::Vector3d accel_rate = Eigen::Vector3d::Zero();  // mean counts/s over the window
  Eigen::Vector3d gyro_rate = Eigen::Vector3d::Zero();
  /// Covariance of those means ((counts/s)², accel x, y, z then gyro x, y, z): the station's own
  /// noise (window_rate_covariance, or the sample spreads).
  Eigen::Matrix<double, 6, 6> rate_covariance = Eigen::Matrix<double, 6, 6>::Zero();
  double encoder_resolution = 0.0;  // rad per encoder count (uniform ±½ count), 0: not known
  /// The measured angles when they come from elsewhere (the probe's own attitude frame, rounded
  /// on the wire); the count rates are then those of the same window, for the uncertainty.
  std::optional<ToolAngles> measured;
};

struct AngleCheck {
  bool reported = false;       // defined at this station (docs/verification.md §Judging)
  double set = 0.0;            // the stand angle of the plan (azimuth: of the stand, not from north)
  double reference = 0.0;      // the true angle: encoders, tilt and north offset
  double measured = 0.0;
  double error = 0.0;          // measured − reference, wrapped into (−π, π] for the turning angles
  double expanded_uncertainty = 0.0;  // U (k = 2) of the error
  double calibration_part = 0.0;      // U of the calibration's covariance alone
  double normalised = 0.0;     // error / U
  std::optional<bool> spec;    // within the specification; empty: not judged
  std::optional<bool> target;  // within our target's tolerance; empty: not judged
};

struct StationCheck {
  std::array<AngleCheck, 4> angles;  // by Angle
  bool spec_pass = true;             // every judged angle within the specification
  bool target_pass = true;           // every judged angle within our target's tolerance
  const AngleCheck& operator[](Angle a) const { return angles[static_cast<std::size_t>(a)]; }
};

/// Measures, propagates and judges one station. U = 2·sqrt(Jp Σp Jpᵀ + Jn Σn Jnᵀ + Je Σe Jeᵀ):
/// Jp, Jn, Je the error's derivatives by the calibration's parameters, the mean count rates and
/// the encoder angles (central differences), Σp the calibration's covariance, Σn the station's
/// rate covariance, Σe the encoders' quantisation (resolution²/12).
StationCheck check_station(const CalibrationKnowledge& k, const StationInput& in, const Tolerances& tol = Tolerances::defaults());

/// Whether a set of normalised errors is consistent with their k = 2 uncertainties: none beyond 2
/// (4σ) and no more beyond 1 than a binomial of n draws at 4.55 % gives with probability 99 %.
struct Consistency {
  std::size_t count = 0;        // normalised errors judged
  std::size_t beyond_one = 0;   // |E_n| > 1
  std::size_t allowed = 0;      // at most this many beyond 1
  double largest = 0.0;         // max |E_n|
  bool consistent = true;
};
Consistency normalised_consistency(const std::vector<double>& normalised);

/// The verdicts over every station.
struct Verdicts {
  bool specification = true;    // every station within the paper's specification
  bool target_tolerances = true;  // every station within our target's tolerances
  Consistency consistency;      // of every reported normalised error
  bool target() const { return target_tolerances && consistency.consistent; }
};
Verdicts verdicts(const std::vector<StationCheck>& stations);

}  // namespace fogcal::calib
