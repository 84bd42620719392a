#pragma once
// Random-error parameters of the sensors (IEEE Std 952 / the paper's §5), all SI.

#include <cmath>
#include <numbers>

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

}  // namespace fogcal::model
