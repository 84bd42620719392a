#pragma once
// Random sensor errors generated from Allan parameters, one sample period at a time.
// Bias instability (flicker, 1/f rate PSD) is approximated by a bank of first-order
// Gauss-Markov processes with log-spaced correlation times; see docs/model.md §Noise.

#include <cstdint>
#include <vector>

#include "fogcal/model/noise_model.hpp"
#include "fogcal/sim/gaussian.hpp"

namespace fogcal::sim {

/// 1/f ("flicker") rate noise of Allan floor (2 ln2/π)·B², as the sum of the Gauss-Markov
/// stages of model::flicker_stages.
class FlickerProcess {
 public:
  FlickerProcess() = default;
  FlickerProcess(double bias_instability, double sample_period, Rng& rng);
  /// Mean of the process over the next sample period (its value at the period's start).
  double next(Rng& rng);

 private:
  struct Stage {
    double phi = 0.0;     // exp(−Δt/τc)
    double drive = 0.0;   // σ·√(1 − φ²)
    double state = 0.0;
  };
  std::vector<Stage> stages_;
};

/// Angle-increment errors of one gyro channel, rad per sample period.
class GyroNoiseSource {
 public:
  GyroNoiseSource() = default;
  GyroNoiseSource(const model::GyroNoise& noise, double sample_period, Rng& rng);
  double next(Rng& rng);

 private:
  model::GyroNoise noise_;
  double dt_ = 0.1;
  double previous_quantization_ = 0.0;
  double rate_walk_ = 0.0;   // current rate random walk value, rad/s
  double elapsed_ = 0.0;     // s, for the rate ramp
  FlickerProcess flicker_;
};

/// Velocity-increment errors of one accelerometer channel, m/s per sample period.
class AccelNoiseSource {
 public:
  AccelNoiseSource() = default;
  AccelNoiseSource(const model::AccelNoise& noise, double sample_period, Rng& rng);
  double next(Rng& rng);

 private:
  model::AccelNoise noise_;
  double dt_ = 0.1;
  FlickerProcess flicker_;
};

}  // namespace fogcal::sim
