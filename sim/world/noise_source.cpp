#include "fogcal/sim/noise_source.hpp"

#include <cmath>
#include <numbers>

namespace fogcal::sim {

FlickerProcess::FlickerProcess(double b, double dt, Rng& rng) {
  for (const model::MarkovStage& m : model::flicker_stages(b, dt)) {
    Stage s;
    s.phi = std::exp(-dt / m.tau);
    s.drive = m.sigma * std::sqrt(1.0 - s.phi * s.phi);
    s.state = m.sigma * rng.normal();  // start stationary: no warm-up transient
    stages_.push_back(s);
  }
}

double FlickerProcess::next(Rng& rng) {
  double sum = 0.0;
  for (Stage& s : stages_) {
    sum += s.state;
    s.state = s.phi * s.state + s.drive * rng.normal();
  }
  return sum;
}

GyroNoiseSource::GyroNoiseSource(const model::GyroNoise& n, double dt, Rng& rng)
    : noise_(n), dt_(dt), flicker_(n.bias_instability, dt, rng) {
  if (n.quantization > 0.0) previous_quantization_ = n.quantization * rng.normal();
}

double GyroNoiseSource::next(Rng& rng) {
  double angle = 0.0;
  if (noise_.quantization > 0.0) {  // white angle noise: AVAR 3Q²/τ²
    const double q = noise_.quantization * rng.normal();
    angle += q - previous_quantization_;
    previous_quantization_ = q;
  }
  if (noise_.angle_random_walk > 0.0) angle += noise_.angle_random_walk * std::sqrt(dt_) * rng.normal();
  double rate = flicker_.next(rng) + noise_.rate_ramp * (elapsed_ + 0.5 * dt_);
  if (noise_.rate_random_walk > 0.0) {
    // Integrated random walk over the period: mean of the walk plus its within-period part.
    const double step = noise_.rate_random_walk * std::sqrt(dt_) * rng.normal();
    rate += rate_walk_ + 0.5 * step;
    rate_walk_ += step;
  }
  elapsed_ += dt_;
  return angle + rate * dt_;
}

AccelNoiseSource::AccelNoiseSource(const model::AccelNoise& n, double dt, Rng& rng)
    : noise_(n), dt_(dt), flicker_(n.bias_instability, dt, rng) {}

double AccelNoiseSource::next(Rng& rng) {
  double dv = flicker_.next(rng) * dt_;
  if (noise_.white > 0.0) dv += noise_.white * std::sqrt(dt_) * rng.normal();
  return dv;
}

}  // namespace fogcal::sim
