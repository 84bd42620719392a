#include "fogcal/sim/noise_source.hpp"

#include <cmath>
#include <numbers>

namespace fogcal::sim {

namespace {
double gauss(std::mt19937_64& rng) { return std::normal_distribution<double>(0.0, 1.0)(rng); }
}  // namespace

FlickerProcess::FlickerProcess(double b, double dt, std::mt19937_64& rng) {
  for (const model::MarkovStage& m : model::flicker_stages(b, dt)) {
    Stage s;
    s.phi = std::exp(-dt / m.tau);
    s.drive = m.sigma * std::sqrt(1.0 - s.phi * s.phi);
    s.state = m.sigma * gauss(rng);  // start stationary: no warm-up transient
    stages_.push_back(s);
  }
}

double FlickerProcess::next(std::mt19937_64& rng) {
  double sum = 0.0;
  for (Stage& s : stages_) {
    sum += s.state;
    s.state = s.phi * s.state + s.drive * gauss(rng);
  }
  return sum;
}

GyroNoiseSource::GyroNoiseSource(const model::GyroNoise& n, double dt, std::mt19937_64& rng)
    : noise_(n), dt_(dt), flicker_(n.bias_instability, dt, rng) {
  if (n.quantization > 0.0) previous_quantization_ = n.quantization * gauss(rng);
}

double GyroNoiseSource::next(std::mt19937_64& rng) {
  double angle = 0.0;
  if (noise_.quantization > 0.0) {  // white angle noise: AVAR 3Q²/τ²
    const double q = noise_.quantization * gauss(rng);
    angle += q - previous_quantization_;
    previous_quantization_ = q;
  }
  if (noise_.angle_random_walk > 0.0) angle += noise_.angle_random_walk * std::sqrt(dt_) * gauss(rng);
  double rate = flicker_.next(rng) + noise_.rate_ramp * (elapsed_ + 0.5 * dt_);
  if (noise_.rate_random_walk > 0.0) {
    // Integrated random walk over the period: mean of the walk plus its within-period part.
    const double step = noise_.rate_random_walk * std::sqrt(dt_) * gauss(rng);
    rate += rate_walk_ + 0.5 * step;
    rate_walk_ += step;
  }
  elapsed_ += dt_;
  return angle + rate * dt_;
}

AccelNoiseSource::AccelNoiseSource(const model::AccelNoise& n, double dt, std::mt19937_64& rng)
    : noise_(n), dt_(dt), flicker_(n.bias_instability, dt, rng) {}

double AccelNoiseSource::next(std::mt19937_64& rng) {
  double dv = flicker_.next(rng) * dt_;
  if (noise_.white > 0.0) dv += noise_.white * std::sqrt(dt_) * gauss(rng);
  return dv;
}

}  // namespace fogcal::sim
