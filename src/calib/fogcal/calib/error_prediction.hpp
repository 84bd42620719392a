#pragma once
// What a solver's errors should be, from the noise model: linear propagation of the covariance of
// the observations' errors through the solver (docs/model.md §Predicted errors).

#include <Eigen/Core>
#include <array>
#include <functional>
#include <limits>
#include <optional>
#include <vector>

#include "fogcal/calib/observations.hpp"
#include "fogcal/model/noise_model.hpp"
#include "fogcal/model/sensor_model.hpp"

namespace fogcal::calib {

struct ProbeNoiseModel {
  std::array<model::GyroNoise, 3> gyro{};
  std::array<model::AccelNoise, 3> accel{};
  double sample_period = 0.1;  // s
  bool quantized = false;      // whole counts with the remainder carried: ±1 count at each window end
};

/// The observations as one vector: per point accel_rate(3), gyro_rate(3); then per turn
/// gyro_counts(3), accel_counts(3).
Eigen::VectorXd observation_vector(const Observations& obs);
Observations with_observation_vector(const Observations& obs, const Eigen::VectorXd& v);

/// Mean and covariance of the observation errors (in counts/s for points, counts for turns),
/// given the times and durations the observations carry and the sensors' scale factors.
/// Rate random walk and the rate ramp start at time 0 of the observations' clock.
struct ObservationErrors {
  Eigen::VectorXd mean;
  Eigen::MatrixXd covariance;
};
/// `longest_correlation` (s) leaves out the bias instability's Gauss–Markov stages whose
/// correlation time is longer (their errors look like a constant bias over the observations).
ObservationErrors observation_errors(const Observations& obs, const ProbeNoiseModel& noise,
                                     const model::CoefficientSet& coefficients,
                                     double longest_correlation = std::numeric_limits<double>::infinity());

/// The covariance of the mean count rates (accelerometer x, y, z, then gyro x, y, z; (counts/s)²)
/// of one static window of `duration` s, from the noise model: white noise (angle and velocity
/// random walk), quantisation, the bias instability's stages whose correlation time is at most
/// the window, and the rate random walk grown within the window. It leaves out the slower parts of
/// the bias (longer correlation, the walk before the window); a verification station needs them
/// (station_rate_covariance).
Eigen::Matrix<double, 6, 6> window_rate_covariance(const ProbeNoiseModel& noise, const model::CoefficientSet& coefficients,
                                                    double duration);

/// A span of the probe clock, s.
struct TimeSpan {
  double begin = 0.0, end = 0.0;
};

/// The covariance of a verification station's mean count-rate errors (accelerometer x, y, z, then
/// gyro x, y, z; (counts/s)²) as they reach its attitude error, from the noise model
/// (docs/verification.md §What is computed): the window [start, start + duration] of the probe
/// clock with every bias-instability stage and the rate random walk from time 0, C_ss, less twice
/// its covariance with the noise averaged over the calibration's span, C_sc. The calibration's
/// bias estimate absorbed that average, whose variance C_cc its covariance Σ_p already holds, so
/// that Σ_p + C_ss − 2 C_sc is the variance of the bias's change from the calibration to the
/// station: nothing between a window and the calibration just before it, the bias instability's
/// and the rate random walk's drift over hours. Without a calibration span (another store, a
/// probe clock reset since), C_ss alone: the drift taken as uncorrelated with the calibration.
Eigen::Matrix<double, 6, 6> station_rate_covariance(const ProbeNoiseModel& noise, const model::CoefficientSet& coefficients,
                                                     double start, double duration, const std::optional<TimeSpan>& calibration);

/// The least covariance any calibration can leave in stations' mean count-rate errors (the drift
/// floor, docs/verification.md §Dwell): each station window's mean noise predicted at best from
/// the probe's whole record over [0, record_end] — `windows` contiguous window means, the bias an
/// unknown constant (ordinary kriging, per channel, the channels independent) — and the
/// prediction errors' joint covariance over the stations: 6 rows per station (accelerometer x, y,
/// z, gyro x, y, z; (counts/s)²), in `stations` order. A calibration is a function of that record,
/// with less than all of it and its own white noise, so its Σ_p's bias share plus Σ_n is at least
/// this. Needs windows ≥ 1.
Eigen::MatrixXd drift_floor_covariance(const ProbeNoiseModel& noise, const model::CoefficientSet& coefficients,
                                       double record_end, int windows, const std::vector<TimeSpan>& stations);

using Solver = std::function<model::CoefficientSet(const Observations&)>;

/// Predicted RMS error of every engineering value (model::engineering_values order) of `solver`:
/// sqrt(J Σ Jᵀ + (J μ)²) with J the solver's Jacobian by central differences of one σ.
std::vector<double> predict_errors(const Observations& obs, const ProbeNoiseModel& noise,
                                   const model::CoefficientSet& coefficients, const Solver& solver);

}  // namespace fogcal::calib
