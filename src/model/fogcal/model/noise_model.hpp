#pragma once
// Random-error parameters of the sensors (IEEE Std 952 / the paper's §5), all SI.

#include <cmath>
#include <numbers>
#include <vector>

namespace fogcal::model {

/// Allan-variance terms of one gyro channel.
struct GyroNoise {
  double quantization = 0.0;         // Q, rad
  double angle_random_walk = 0.0;    // N, rad/√s
  double bias_instability = 0.0;     // B, rad/s
  double rate_random_walk = 0.0;     // K, rad/s^1.5
  double rate_ramp = 0.0;            // R, rad/s²
};

/// Random errors of one accelerometer channel.
struct AccelNoise {
  double white = 0.0;             // velocity random walk, m/s² per √Hz (= m/s/√s)
  double bias_instability = 0.0;  // B, m/s²
};

/// σ²(τ) of the overlapping Allan variance of a rate with these terms (IEEE Std 952 forms):
///   3Q²/τ² + N²/τ + (2 ln2/π) B² + K² τ/3 + R² τ²/2.
inline double allan_variance(const GyroNoise& n, double tau) {
  const double q = n.quantization, N = n.angle_random_walk, B = n.bias_instability,
               K = n.rate_random_walk, R = n.rate_ramp;
  return 3.0 * q * q / (tau * tau) + N * N / tau + 2.0 * std::numbers::ln2 / std::numbers::pi * B * B +
         K * K * tau / 3.0 + R * R * tau * tau / 2.0;
}

inline double allan_variance(const AccelNoise& n, double tau) {
  return n.white * n.white / tau + 2.0 * std::numbers::ln2 / std::numbers::pi * n.bias_instability *
                                       n.bias_instability;
}

/// One first-order Gauss-Markov process: stationary variance σ², correlation time τ.
struct MarkovStage {
  double sigma = 0.0;  // same unit as the rate it adds to
  double tau = 0.0;    // s
};

/// Bias instability B realised as band-limited 1/f noise: Gauss-Markov stages whose correlation
/// times run from 10 sample periods to 1e5 s in steps of 3. A stage of variance σ² and correlation
/// time τ has PSD 2σ²τ/(1 + (2πfτ)²); stages spaced by a factor r add up to σ²/(2 f ln r) between
/// the extreme corners, and IEEE 952 flicker has PSD B²/(2π f), hence σ² = B² ln r / π per stage.
/// A pure 1/f process has unbounded variance; the 1e5 s corner is what makes a prediction finite.
/// The simulator generates this process and the error predictions use its covariance.
inline std::vector<MarkovStage> flicker_stages(double bias_instability, double sample_period) {
  constexpr double kRatio = 3.0, kLongest = 1e5;
  std::vector<MarkovStage> stages;
  if (!(bias_instability > 0.0)) return stages;
  const double sigma = bias_instability * std::sqrt(std::log(kRatio) / std::numbers::pi);
  for (double tau = 10.0 * sample_period; tau <= kLongest; tau *= kRatio) stages.push_back({sigma, tau});
  return stages;
}

}  // namespace fogcal::model
