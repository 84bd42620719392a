#pragma once
// The full-model fit (docs/model.md §Full fit): one generalised least-squares problem over every
// static point and rate turn, with the stand's north offset and tilt as nuisance parameters, the
// earth rate and gravity integrated exactly over each turn's motion profile, residuals whitened by
// the full covariance of the observation errors, uncertainties from ceres::Covariance, and a
// normalised residual of every point and turn.

#include <Eigen/Core>
#include <cstddef>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "fogcal/calib/error_prediction.hpp"
#include "fogcal/calib/observations.hpp"
#include "fogcal/model/coefficient_layout.hpp"
#include "fogcal/model/sensor_model.hpp"
#include "fogcal/model/temperature_model.hpp"

namespace fogcal::calib {

/// The fit's parameter vector, in this order: the 33 engineering values in their own units
/// (model::coefficient_blocks), the stand's north offset and tilt (the rotation vector's north and
/// east components; its vertical component would be the north offset), and, with
/// FullFitOptions::bias_drift, a linear drift of each gyro bias from time 0. A misalignment
/// parameter p gives the axis component sin(p·1″), so its engineering value asin(·)/1″ is p itself:
/// the covariance of the parameters is that of the engineering values. docs/model.md §Full fit.
namespace fit_blocks {
using model::BlockShape;
inline constexpr model::ParameterBlock kNorthOffset =
    model::next_block(model::coefficient_blocks::kGyroMisalignment, "stand", "north_offset", "deg", BlockShape::Single);
inline constexpr model::ParameterBlock kTiltNorth =
    model::next_block(kNorthOffset, "stand", "tilt_north", "arcmin", BlockShape::Single);
inline constexpr model::ParameterBlock kTiltEast =
    model::next_block(kTiltNorth, "stand", "tilt_east", "arcmin", BlockShape::Single);
inline constexpr model::ParameterBlock kBiasDrift =
    model::next_block(kTiltEast, "gyro", "bias_drift", "deg_per_h_per_h", BlockShape::PerAxis);
}  // namespace fit_blocks

/// The blocks of the parameter vector, in order (names as in UnobservableError::parameters()).
/// With FullFitOptions::temperature the polynomial terms follow them, a_1 … a_d of each term in
/// the model's order, named model::temperature_term_name ("accel.x.bias.tc1").
std::vector<model::ParameterBlock> fit_parameter_blocks(bool bias_drift);

/// At most this many temperature polynomial terms in one fit (12 coefficients of degree 3).
inline constexpr int kMaxTemperatureTerms = 36;

struct FullFitOptions {
  /// With a noise model: generalised least squares with the full covariance of the observation
  /// errors from observation_errors() (correlated across points); its mean is subtracted from the
  /// observations. Without: each observation weighted by its own sample spread, the covariance
  /// scaled by max(1, χ²/ν).
  std::optional<ProbeNoiseModel> noise;
  /// Estimate a linear drift of each gyro bias over the run time (°/h per hour, from time 0).
  bool bias_drift = false;
  /// The joint fit over temperature (docs/model.md §Temperature model): these coefficients are
  /// polynomials of the given degrees in each observation's own mean temperature about the model's
  /// reference temperature (its slopes are the starting values), and the coefficients reported
  /// are those at the reference temperature. Every rate turn then needs its temperature.
  std::optional<model::TemperatureModel> temperature;
  /// A point or turn whose normalised residual exceeds this is flagged to be re-acquired.
  double reacquire_threshold = 4.0;
  /// Refit without the flagged observations (the coefficients then rest on the others; the flagged
  /// ones should be re-acquired). Otherwise the coefficients use every observation.
  bool exclude_flagged = true;
  int max_iterations = 50;
};

/// One engineering value with its uncertainty (same name, unit and order as
/// model::engineering_values).
struct EstimatedValue {
  std::string name;
  std::string unit;
  double value = 0.0;
  double sigma = 0.0;     // 1σ standard uncertainty
  double expanded = 0.0;  // k = 2 expanded uncertainty
};

/// The stand as the fit sees it: bench information for the operator.
struct StandEstimate {
  double north_offset = 0.0;        // rad, [0, 2π): heading of azimuth zero, clockwise from north
  double north_offset_sigma = 0.0;  // rad
  double tilt = 0.0;                // rad, lean of the azimuth axis from the vertical
  double tilt_sigma = 0.0;          // rad
  double tilt_direction = 0.0;      // rad, [0, 2π): azimuth towards which the axis leans
  double tilt_direction_sigma = 0.0;
  double tilt_north = 0.0, tilt_east = 0.0;  // rad: the tilt rotation vector's N and E components
  double tilt_north_sigma = 0.0, tilt_east_sigma = 0.0;  // rad
};

/// Normalised residual of one static point or rate turn (docs/model.md §Diagnostics).
struct ObservationDiagnostic {
  enum class Kind { StaticPoint, RateTurn };
  Kind kind = Kind::StaticPoint;
  std::size_t index = 0;        // into Observations::points or ::turns
  model::UpAxis up = model::UpAxis::PlusZ;
  double heading = 0.0;         // rad (static points: nominal heading; turns: the angle turned)
  double statistic = 0.0;       // outlier-shift χ² of its 6 components
  int dof = 0;                  // degrees of freedom of that χ²
  double normalised = 0.0;      // equivalent normal deviate of the χ² tail (Wilson–Hilferty), σ
  bool reacquire = false;       // normalised > FullFitOptions::reacquire_threshold
  /// Observed − predicted at the final parameters (flagged observations included), per channel
  /// x, y, z: counts/s for a static point (mean rates), counts over the window for a turn. The
  /// observation is the one the fit used: the noise model's mean error (rate ramp) removed.
  Eigen::Vector3d accel_residual = Eigen::Vector3d::Zero();
  Eigen::Vector3d gyro_residual = Eigen::Vector3d::Zero();
};

struct FullFitResult {
  model::CoefficientSet coefficients;
  std::vector<EstimatedValue> values;     // 33, model::engineering_values order
  Eigen::MatrixXd covariance;             // 33×33, engineering units
  Eigen::MatrixXd correlation;            // 33×33
  StandEstimate stand;
  std::optional<Eigen::Vector3d> bias_drift;        // rad/s², when estimated
  std::optional<Eigen::Vector3d> bias_drift_sigma;  // rad/s²
  /// With FullFitOptions::temperature: the estimated polynomials, and each a_k with its σ
  /// (names model::temperature_term_name, units model::temperature_term_unit), in the model's
  /// order. Their covariance with everything else is in parameter_covariance.
  std::optional<model::TemperatureModel> temperature_model;
  std::vector<EstimatedValue> temperature_values;
  double chi2 = 0.0;                      // whitened residual sum of squares at the solution
  int dof = 0;                            // residuals − parameters
  double chi2_per_dof = 0.0;
  bool noise_model_weights = false;       // weights from the noise model (else sample spreads)
  double covariance_scale = 1.0;          // factor applied to the covariance (see options)
  std::vector<ObservationDiagnostic> diagnostics;  // points first, then turns
  /// Every estimated parameter, nuisance ones and temperature terms included, in
  /// fit_parameter_blocks() order then the temperature terms: names,
  /// units (the blocks' engineering units), values and covariance.
  std::vector<std::string> parameter_names;
  std::vector<std::string> parameter_units;
  Eigen::VectorXd parameter_values;       // in those units
  Eigen::MatrixXd parameter_covariance;   // in those units (its top-left 33×33 is `covariance`)
  int iterations = 0;
  std::string solver_report;              // ceres::Solver::Summary::BriefReport()
  /// Indices of `diagnostics` flagged for re-acquisition.
  std::vector<std::size_t> flagged() const;
};

/// Thrown when the observations do not determine every parameter; names them.
class UnobservableError : public std::runtime_error {
 public:
  UnobservableError(const std::string& message, std::vector<std::string> parameters)
      : std::runtime_error(message), parameters_(std::move(parameters)) {}
  const std::vector<std::string>& parameters() const { return parameters_; }

 private:
  std::vector<std::string> parameters_;
};

/// Fits the full model. Throws std::invalid_argument for unusable input (no observations, zero
/// spread without a noise model, a turn without a motion profile), UnobservableError for a
/// rank-deficient problem, std::runtime_error when the solver fails.
FullFitResult fit_full(const Observations& observations, const FullFitOptions& options);

/// What no probe's calibration looks like (docs/model.md §Plausibility): a result beyond these
/// comes from a bench wired or configured against fogcal's conventions, not from a probe.
struct PlausibilityBounds {
  double scale_error = 0.05;       // |scale error| of any accelerometer or gyro, as a fraction
  double misalignment = 0.01745329251994329577;  // rad (1°): |misalignment| of any axis pair
  double chi2_per_dof = 10.0;      // far above 1 ...
  double flagged_fraction = 0.5;   // ... with more than this fraction of the observations flagged
};

/// Empty if `fit` is plausible; else one finding a line, naming the value and the bound
/// ("gyro.z.scale_error = -1999914 ppm, beyond ±50000 ppm").
std::vector<std::string> implausibilities(const FullFitResult& fit, const PlausibilityBounds& bounds);

/// Integrals over a turn's window of cos and sin of the azimuth encoder angle, ∫cos a(t) dt and
/// ∫sin a(t) dt, from its trapezoidal profile by piecewise Gauss–Legendre quadrature (exact to
/// rounding). Exposed for tests.
struct TurnIntegrals {
  double cos_integral = 0.0, sin_integral = 0.0;
};
TurnIntegrals turn_integrals(const RateTurn& turn);

}  // namespace fogcal::calib
