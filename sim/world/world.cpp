#include "fogcal/sim/world.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "fogcal/model/rotation.hpp"
#include "fogcal/model/stand.hpp"
#include "fogcal/model/units.hpp"

namespace fogcal::sim {

using model::rot_y;
using model::rot_z;
using namespace fogcal::units;

NoisePreset parse_noise_preset(const std::string& name) {
  if (name == "none") return NoisePreset::None;
  if (name == "default") return NoisePreset::Default;
  if (name == "table1") return NoisePreset::Table1;
  throw std::invalid_argument("unknown noise preset '" + name + "' (expected none, default or table1)");
}

const char* to_string(NoisePreset p) {
  switch (p) {
    case NoisePreset::None: return "none";
    case NoisePreset::Default: return "default";
    case NoisePreset::Table1: return "table1";
  }
  return "?";
}

ProbeNoise ProbeNoise::preset(NoisePreset p) {
  ProbeNoise n;
  if (p == NoisePreset::None) return n;
  n.quantize = true;
  n.temperature_white = 0.01;
  const double arw_deg_per_rth[3] = {0.009, 0.006, 0.005};  // Table 1, N
  for (int i = 0; i < 3; ++i) {
    n.gyro[i].angle_random_walk = arw_deg_per_rth[i] * kDegPerRootHour;
    n.accel[i].white = 10.0 * kMicroG;
    n.accel[i].bias_instability = 5.0 * kMicroG;
  }
  if (p == NoisePreset::Default) {
    for (auto& g : n.gyro) {
      g.bias_instability = 0.02 * kDegPerHour;
      g.rate_random_walk = 0.01 * kDegPerHourPow1_5;
    }
  } else {  // Table 1 verbatim
    const double q_urad[3] = {0.993, 1.579, 1.314};
    const double k[3] = {2.326, 2.818, 0.355};
    const double r[3] = {0.0, 0.0, 0.032};
    for (int i = 0; i < 3; ++i) {
      n.gyro[i].quantization = q_urad[i] * kMicroRad;
      n.gyro[i].rate_random_walk = k[i] * kDegPerHourPow1_5;
      n.gyro[i].rate_ramp = r[i] * kDegPerHour2;
    }
  }
  return n;
}

model::CoefficientSet random_coefficients(std::mt19937_64& rng, const model::NominalScales& nominal) {
  std::normal_distribution<double> gauss(0.0, 1.0);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  auto sign = [&] { return uniform(rng) < 0.5 ? -1.0 : 1.0; };
  auto axes = [&](double sigma) {
    Eigen::Matrix3d u = Eigen::Matrix3d::Identity();
    for (int a = 0; a < 3; ++a) {
      for (int b = 0; b < 3; ++b)
        if (a != b) u(a, b) = sigma * gauss(rng);
      u.row(a).normalize();
    }
    return u;
  };
  model::CoefficientSet c = model::CoefficientSet::ideal(nominal);
  for (int j = 0; j < 3; ++j) c.accel.scale[j] = nominal.accel[j] * (1.0 + 100.0 * kPpm * gauss(rng));
  for (int j = 0; j < 3; ++j)
    c.accel.bias[j] = (2.0 * uniform(rng) - 1.0) * 1000.0 * kMicroG * c.accel.scale[j];  // ≤ 1 mg
  c.accel.axes = axes(100.0 * kArcsec);
  for (int i = 0; i < 3; ++i) c.gyro.bias[i] = sign() * (0.1 + 0.1 * uniform(rng)) * kDegPerHour;
  for (int i = 0; i < 3; ++i)
    for (int k = 0; k < 3; ++k)
      c.gyro.g_sensitivity(i, k) = 0.05 * gauss(rng) * kDegPerHour / kStandardGravity;
  for (int i = 0; i < 3; ++i) c.gyro.scale[i] = nominal.gyro[i] * (1.0 + 100.0 * kPpm * gauss(rng));
  c.gyro.axes = axes(100.0 * kArcsec);
  return c;
}

WorldConfig random_world(const WorldOptions& o) {
  std::mt19937_64 rng(o.seed ^ 0x9E3779B97F4A7C15ull);
  std::uniform_real_distribution<double> angle(0.0, 2.0 * kPi);
  WorldConfig w;
  w.seed = o.seed;
  w.site.latitude = o.latitude;
  w.site.height = o.height;
  w.stand.axis_count = o.stand_axes;
  w.stand.tilt = o.tilt;
  w.stand.tilt_direction = angle(rng);
  const double offset = angle(rng);
  w.stand.north_offset = o.north_offset ? *o.north_offset : offset;
  w.stand.positioning_error = o.positioning_error;
  w.probe.coefficients = o.coefficients ? *o.coefficients : random_coefficients(rng, o.nominal);
  w.probe.noise = ProbeNoise::preset(o.noise);
  if (o.temperature_dependent) {  // its own stream: the rest of the world is that of the same seed without it
    std::mt19937_64 thermal(o.seed ^ 0xD1B54A32D192ED03ull);
    w.probe.temperature_model = random_temperature_model(thermal);
  }
  return w;
}

model::TemperatureModel random_temperature_model(std::mt19937_64& rng) {
  namespace b = model::coefficient_blocks;
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  auto between = [&](double lo, double hi) { return (uniform(rng) < 0.5 ? -1.0 : 1.0) * (lo + (hi - lo) * uniform(rng)); };
  model::TemperatureModel m;
  m.reference_temperature = 25.0;
  const int cubic_axis = static_cast<int>(3.0 * uniform(rng)) % 3;
  for (int j = 0; j < 3; ++j) {
    std::vector<double> bias{between(10.0, 40.0), between(0.05, 0.2)};
    if (j == cubic_axis) bias.push_back(between(1e-3, 3e-3));
    m.terms.push_back({b::kAccelBias.offset + j, bias});
  }
  for (int j = 0; j < 3; ++j) m.terms.push_back({b::kAccelScaleError.offset + j, {between(10.0, 40.0), between(0.02, 0.1)}});
  for (int j = 0; j < 3; ++j) m.terms.push_back({b::kGyroBias.offset + j, {between(2e-3, 5e-3)}});
  for (int j = 0; j < 3; ++j) m.terms.push_back({b::kGyroScaleError.offset + j, {between(0.5, 2.0)}});
  return m;
}

void World::set_probe_temperature(double degc) {
  if (!std::isfinite(degc)) throw std::invalid_argument("probe temperature must be finite");
  if (degc == temperature_ && sequence_ > 0) return;  // unchanged since the first frame: the coefficients stand
  temperature_ = degc;
  coefficients_ = model::coefficients_at(config_.probe.coefficients, config_.probe.temperature_model, degc);
}

double World::Profile::end_time() const {
  if (ramp) return v1 != 0.0 ? std::numeric_limits<double>::infinity() : t0 + t_acc;
  return t0 + 2.0 * t_acc + t_flat;
}

double World::Profile::velocity(double t) const {
  if (ramp) {
    const double s = std::max(t - t0, 0.0);
    if (s >= t_acc) return v1;
    return v0 + (v1 > v0 ? accel : -accel) * s;
  }
  const double s = t - t0;
  if (s <= 0.0 || s >= 2.0 * t_acc + t_flat) return 0.0;
  const double sign = delta < 0.0 ? -1.0 : 1.0;
  if (s <= t_acc) return sign * accel * s;
  if (s <= t_acc + t_flat) return sign * accel * t_acc;
  return sign * accel * (2.0 * t_acc + t_flat - s);
}

double World::Profile::position(double t) const {
  if (ramp) {
    const double s = std::max(t - t0, 0.0);
    const double a = v1 > v0 ? accel : -accel;
    if (s <= t_acc) return p0 + v0 * s + 0.5 * a * s * s;
    return p0 + v0 * t_acc + 0.5 * a * t_acc * t_acc + v1 * (s - t_acc);
  }
  const double s = std::clamp(t - t0, 0.0, 2.0 * t_acc + t_flat);
  const double sign = delta < 0.0 ? -1.0 : 1.0;
  const double peak = accel * t_acc;
  double d;
  if (s <= t_acc) {
    d = 0.5 * accel * s * s;
  } else if (s <= t_acc + t_flat) {
    d = 0.5 * accel * t_acc * t_acc + peak * (s - t_acc);
  } else {
    const double r = 2.0 * t_acc + t_flat - s;  // time left
    d = std::abs(delta) - 0.5 * accel * r * r;
  }
  return p0 + sign * d;
}

World::World(const WorldConfig& config) : config_(config), rng_(config.seed) {
  model::validate(config_.probe.temperature_model);
  set_probe_temperature(config_.probe.temperature);
  if (config_.stand.axis_count != 1 && config_.stand.axis_count != 3)
    throw std::invalid_argument("stand axis_count must be 1 or 3");
  if (!(config_.probe.sample_rate > 0.0)) throw std::invalid_argument("probe sample_rate must be positive");
  tilt_ = model::stand_tilt(config_.stand.tilt, config_.stand.tilt_direction);
  const double dt = sample_period();
  for (int i = 0; i < 3; ++i) gyro_noise_[i] = GyroNoiseSource(config_.probe.noise.gyro[i], dt, rng_);
  for (int i = 0; i < 3; ++i) accel_noise_[i] = AccelNoiseSource(config_.probe.noise.accel[i], dt, rng_);
  if (config_.probe.noise.quantize) {
    for (int i = 0; i < 3; ++i) gyro_remainder_[i] = rng_.uniform();
    for (int i = 0; i < 3; ++i) accel_remainder_[i] = rng_.uniform();
  }
}

void World::move_by(int axis, double delta, double rate, double accel) {
  if (axis < 0 || axis >= config_.stand.axis_count) throw std::invalid_argument("no such stand axis");
  if (!(rate > 0.0) || !(accel > 0.0)) throw std::invalid_argument("move rate and acceleration must be positive");
  const double e = config_.stand.positioning_error;
  if (e > 0.0) delta += rng_.uniform(-e, e);
  Profile p;
  p.t0 = time_;
  p.p0 = axis_position(axis, time_);
  p.delta = delta;
  p.rate = std::min(rate, config_.stand.dynamics[axis].max_rate);
  p.accel = std::min(accel, config_.stand.dynamics[axis].max_accel);
  const double d = std::abs(delta);
  if (d < p.rate * p.rate / p.accel) {
    p.t_acc = std::sqrt(d / p.accel);
    p.t_flat = 0.0;
  } else {
    p.t_acc = p.rate / p.accel;
    p.t_flat = (d - p.rate * p.rate / p.accel) / p.rate;
  }
  profile_[axis] = p;
}

void World::move_to(int axis, double target) {
  if (axis < 0 || axis >= config_.stand.axis_count) throw std::invalid_argument("no such stand axis");
  const auto& dyn = config_.stand.dynamics[axis];
  move_by(axis, target - axis_position(axis, time_), dyn.max_rate, dyn.max_accel);
}

void World::run_at(int axis, double rate, double accel) {
  if (axis < 0 || axis >= config_.stand.axis_count) throw std::invalid_argument("no such stand axis");
  if (!std::isfinite(rate) || !(accel > 0.0)) throw std::invalid_argument("rate must be finite, acceleration positive");
  Profile p;
  p.ramp = true;
  p.t0 = time_;
  p.p0 = axis_position(axis, time_);
  p.v0 = profile_[axis].velocity(time_);
  p.v1 = rate;
  p.accel = accel;
  p.t_acc = std::abs(p.v1 - p.v0) / accel;
  profile_[axis] = p;
}

double World::velocity(int axis) const { return profile_[axis].velocity(time_); }

bool World::moving(int axis) const { return time_ < profile_[axis].end_time(); }

bool World::moving() const {
  for (int a = 0; a < 3; ++a)
    if (time_ < profile_[a].end_time()) return true;
  return false;
}

double World::encoder(int axis) const { return axis_position(axis, time_); }

void World::mount(UpAxis up) { mount_ = fixture_mount_for(up); }

double World::axis_position(int axis, double t) const { return profile_[axis].position(t); }

bool World::axis_moving_during(int axis, double t0, double t1) const {
  const Profile& p = profile_[axis];
  return t1 > p.t0 && t0 < p.end_time();
}

Eigen::Matrix3d World::body_to_table_at(double t) const {
  if (config_.stand.axis_count == 1) return mount_;
  return model::body_to_table(axis_position(kInclination, t), axis_position(kToolface, t), mount_);
}

Eigen::Matrix3d World::body_to_ned_at(double t) const {
  return tilt_ * rot_z(config_.stand.north_offset + axis_position(kAzimuth, t)) * body_to_table_at(t);
}

Frame World::next_frame() {
  const double dt = sample_period();
  const double t0 = time_, t1 = time_ + dt;
  const Eigen::Vector3d f_n = config_.site.specific_force_ned();
  const Eigen::Vector3d w_n = config_.site.earth_rate();

  bool moving = false;
  for (int a = 0; a < config_.stand.axis_count; ++a) moving = moving || axis_moving_during(a, t0, t1);

  Eigen::Vector3d force_integral, rate_integral;  // ∫ f_b dt, ∫ ω_b dt over the period
  if (!moving) {
    const Eigen::Matrix3d c_nb = body_to_ned_at(t0).transpose();
    force_integral = c_nb * f_n * dt;
    rate_integral = c_nb * w_n * dt;
  } else {
    // Earth rate and gravity: 3-point Gauss-Legendre over the period.
    constexpr double kNode = 0.7745966692414834;  // √(3/5)
    const double nodes[3] = {-kNode, 0.0, kNode}, weights[3] = {5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0};
    force_integral.setZero();
    rate_integral.setZero();
    for (int k = 0; k < 3; ++k) {
      const double t = t0 + 0.5 * dt * (1.0 + nodes[k]);
      const Eigen::Matrix3d c_nb = body_to_ned_at(t).transpose();
      force_integral += 0.5 * dt * weights[k] * (c_nb * f_n);
      rate_integral += 0.5 * dt * weights[k] * (c_nb * w_n);
    }
    // Stand rotation: each axis's angle increment about its direction in the body. Exact while one
    // axis moves (its direction in the body is then constant), as in a ±360° turn.
    const double tm = 0.5 * (t0 + t1);
    const Eigen::Vector3d ez = Eigen::Vector3d::UnitZ(), ey = Eigen::Vector3d::UnitY();
    const double d_az = axis_position(kAzimuth, t1) - axis_position(kAzimuth, t0);
    rate_integral += d_az * (body_to_table_at(tm).transpose() * ez);
    if (config_.stand.axis_count == 3) {
      const double d_inc = axis_position(kInclination, t1) - axis_position(kInclination, t0);
      const double d_tf = axis_position(kToolface, t1) - axis_position(kToolface, t0);
      rate_integral += d_inc * ((rot_z(axis_position(kToolface, tm)) * mount_).transpose() * ey);
      rate_integral += d_tf * (mount_.transpose() * ez);
    }
  }

  // The sensor model over the period (model/sensor_model.hpp), and the noise: an angle (rad) along
  // each gyro's axis, a velocity (m/s) along each accelerometer's.
  const model::CoefficientSet& c = coefficients_;
  Eigen::Vector3d gyro_noise, accel_noise;
  for (int i = 0; i < 3; ++i) gyro_noise[i] = gyro_noise_[i].next(rng_);
  for (int i = 0; i < 3; ++i) accel_noise[i] = accel_noise_[i].next(rng_);
  const model::CountRates counts = c.window_counts(force_integral, rate_integral, dt);
  Eigen::Vector3d gyro = counts.gyro + c.gyro.scale.cwiseProduct(gyro_noise);
  Eigen::Vector3d accel = counts.accel + c.accel.scale.cwiseProduct(accel_noise);
  if (config_.probe.noise.quantize) {  // pulse outputs: whole counts, the remainder carried on
    auto carry = [](Eigen::Vector3d& value, Eigen::Vector3d& remainder) {
      for (int i = 0; i < 3; ++i) {
        const double total = remainder[i] + value[i];
        value[i] = std::floor(total);
        remainder[i] = total - value[i];
      }
    };
    carry(gyro, gyro_remainder_);
    carry(accel, accel_remainder_);
  }

  Frame f;
  f.sequence = sequence_++;
  time_ = static_cast<double>(sequence_) * dt;  // no accumulated rounding over long records
  f.time = time_;
  f.gyro_counts = gyro;
  f.accel_counts = accel;
  f.temperature = temperature_;
  if (config_.probe.noise.temperature_white > 0.0)
    f.temperature += config_.probe.noise.temperature_white * rng_.normal();
  return f;
}

}  // namespace fogcal::sim
